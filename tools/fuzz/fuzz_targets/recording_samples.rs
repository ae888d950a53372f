//! The lossless kestrel channels of a recording (`kestrel process`, `replay`, `export` read
//! them from users' files): arbitrary bytes as a message of any topic. What decodes must
//! encode back to the same bytes (the format is lossless), and `peek_seq` must agree.
#![no_main]

use kestrel_recording::lossless::{decode, encode, peek_seq};
use kestrel_types::Topic;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let topic = Topic::ALL[usize::from(control) % Topic::ALL.len()];
    let seq = peek_seq(topic, data);
    let Ok(sample) = decode(topic, data) else { return };
    assert_eq!(seq, Some(sample.seq()));
    let mut out = Vec::new();
    encode(sample.as_ref(), &mut out);
    assert_eq!(out, data, "{topic:?}");
});
