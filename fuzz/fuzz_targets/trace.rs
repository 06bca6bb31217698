#![no_main]
//! Fuzz target: see fuzz/README.md. The body lives in `granshear::fuzz_entry` so that
//! tests/fuzz_corpus.rs replays the same code on stable.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    granshear::fuzz_entry::trace(data);
});
