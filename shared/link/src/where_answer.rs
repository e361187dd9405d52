//! The answer to `WHERE` on the terminal channel: the arm's pose and joint angles as the
//! controller prints them. VAL II prints a header line (`X/JT1 Y/JT2 Z/JT3 O/JT4 A/JT5 T/JT6`),
//! a line of the location (X Y Z in millimetres, O A T in degrees) and, below it, the six joint
//! angles in degrees. That layout is reconstructed (valii-sim prints it; no capture of a real
//! controller's answer is public), so it is the profile's `where_answer` setting, to be pinned
//! with a capture of the lab's own controller (`servo link --dump`).
//!
//! Control takes the joint angles and turns them into the pose with the shared forward
//! kinematics (`servo_kinematics`), since VAL's zero of O, A and T is not documented.
//!
//! No allocation: the answer is parsed from a byte buffer the caller owns.

use servo_config::link::WhereAnswer;

/// What one WHERE answer holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WhereReading {
    /// X Y Z, millimetres, O A T, degrees, as printed.
    pub location: [f64; 6],
    /// The six joint angles, degrees.
    pub joints_deg: [f64; 6],
}

/// The numbers of one line, if it holds exactly six.
fn six_numbers(line: &str) -> Option<[f64; 6]> {
    let mut v = [0.0; 6];
    let mut n = 0;
    for word in line.split_whitespace() {
        let x: f64 = word.parse().ok()?;
        if n == 6 || !x.is_finite() {
            return None;
        }
        v[n] = x;
        n += 1;
    }
    (n == 6).then_some(v)
}

/// Parses the answer in `text` (terminal bytes, possibly with more before it). `None` until the
/// whole answer is there.
pub fn parse(text: &[u8], layout: WhereAnswer) -> Option<WhereReading> {
    let text = std::str::from_utf8(text).ok()?;
    match layout {
        WhereAnswer::HeaderLocationJoints => {
            // The last header line, then the next two complete lines of six numbers.
            let start = text.rfind("X/JT1")?;
            let mut lines = text[start..].split("\r\n").skip(1);
            let complete = text[start..].matches("\r\n").count() >= 3;
            if !complete {
                return None;
            }
            let location = six_numbers(lines.next()?)?;
            let joints_deg = six_numbers(lines.next()?)?;
            Some(WhereReading {
                location,
                joints_deg,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ANSWER: &[u8] = b"X/JT1 Y/JT2 Z/JT3 O/JT4 A/JT5 T/JT6\r\n  451.200  -150.050  431.800  90.000  45.000  0.000\r\n    0.000    45.000   180.000   0.000  45.000  0.000\r\n";

    #[test]
    fn the_joints_and_the_location_are_read() {
        let r = parse(ANSWER, WhereAnswer::HeaderLocationJoints).unwrap();
        assert_eq!(r.joints_deg, [0.0, 45.0, 180.0, 0.0, 45.0, 0.0]);
        assert_eq!(r.location[0], 451.2);
    }

    #[test]
    fn a_partial_answer_is_not_read_yet() {
        for n in [0, 10, 40, ANSWER.len() - 1] {
            assert_eq!(
                parse(&ANSWER[..n], WhereAnswer::HeaderLocationJoints),
                None,
                "{n}"
            );
        }
        // Text before it (an earlier prompt) does not matter.
        let mut t = b"ALTER starting\r\n".to_vec();
        t.extend_from_slice(ANSWER);
        assert!(parse(&t, WhereAnswer::HeaderLocationJoints).is_some());
    }

    #[test]
    fn garbage_is_refused() {
        let bad = b"X/JT1\r\n1 2 3 4 5\r\n1 2 3 4 5 6\r\n";
        assert_eq!(parse(bad, WhereAnswer::HeaderLocationJoints), None);
        let nan = b"X/JT1\r\n1 2 3 4 5 6\r\nNaN 2 3 4 5 6\r\n";
        assert_eq!(parse(nan, WhereAnswer::HeaderLocationJoints), None);
    }
}
