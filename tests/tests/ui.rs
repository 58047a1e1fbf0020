//! Compile-fail tests: every construct outside the supported subset is a
//! compile error at its own span that names it and says what is supported.
//! One file per construct in `tests/ui/`; the expected messages are the
//! macro's own. Re-bless with `TRYBUILD=overwrite cargo test -p adrift-tests --test ui`.

#[test]
fn rejected_constructs() {
    let t = trybuild::TestCases::new();
    t.compile_fail("ui/*.rs");
}
