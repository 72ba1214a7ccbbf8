#![no_main]
//! The .vwdag loader must return Ok or Err on any bytes — never panic, hang or over-allocate.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(dag) = vastworld::dag::format::from_bytes(data) {
        // A file that loads is internally consistent: it re-serializes to the same DAG.
        let again = vastworld::dag::format::from_bytes(&vastworld::dag::format::to_bytes(&dag)).expect("re-load");
        assert_eq!(again, dag);
    }
});
