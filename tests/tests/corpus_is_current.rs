//! The checked-in generated corpus is what the generator writes.

#[test]
fn generated_corpus_is_current() {
    use adrift_tests::corpus_gen::{COUNT, SEED, generate};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/generated_corpus.rs");
    let on_disk = std::fs::read_to_string(path).expect("the corpus is checked in");
    assert!(
        on_disk == generate(SEED, COUNT),
        "tests/tests/generated_corpus.rs is stale: run `cargo run -p adrift-tests --bin gen-corpus`"
    );
    const { assert!(COUNT >= 500) };
}
