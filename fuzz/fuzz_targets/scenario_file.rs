#![no_main]
// The body lives in masc::fuzzing so tests/fuzz_corpus.rs replays this
// target's corpus and crash files on stable Rust.
libfuzzer_sys::fuzz_target!(|data: &[u8]| masc::fuzzing::scenario_file(data));
