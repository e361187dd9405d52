//! The ALTER application decoder (and the terminal channel split) on arbitrary data fields:
//! never panics, and what it accepts re-encodes to exactly the bytes it was given.
#![no_main]

use libfuzzer_sys::fuzz_target;
use servo_link::alter::{self, AppMsg};

fuzz_target!(|data: &[u8]| {
    match alter::decode(data) {
        Ok(AppMsg::Req(r)) => assert_eq!(&r.encode()[..], data),
        Ok(AppMsg::Data(d)) => assert_eq!(&d.encode()[..], data),
        Ok(AppMsg::Off) => assert_eq!(&alter::encode_off()[..], data),
        Ok(AppMsg::Err { code }) => assert_eq!(&alter::encode_err(code)[..], data),
        Ok(AppMsg::Terminal(t)) => {
            assert_eq!(data[0], alter::CHANNEL_TERMINAL);
            assert_eq!(t, &data[1..]);
        }
        Err(e) => {
            // The error names what was wrong: it formats without panicking.
            let _ = e.to_string();
        }
    }
});
