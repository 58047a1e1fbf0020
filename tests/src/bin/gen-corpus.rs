//! Writes tests/tests/generated_corpus.rs (see adrift_tests::corpus_gen).

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/generated_corpus.rs");
    let text = adrift_tests::corpus_gen::generate(
        adrift_tests::corpus_gen::SEED,
        adrift_tests::corpus_gen::COUNT,
    );
    if let Err(e) = std::fs::write(path, text) {
        eprintln!("gen-corpus: cannot write {path}: {e}");
        std::process::exit(2);
    }
    println!(
        "wrote {} functions to {path}",
        adrift_tests::corpus_gen::COUNT
    );
}
