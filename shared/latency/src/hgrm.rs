//! HdrHistogram's `.hgrm` percentile distribution, character for character as Java's
//! `AbstractHistogram.outputPercentileDistribution(out, ticksPerHalfDistance, ratio)` prints
//! it (the format HdrHistogram's plotter reads): the same percentile steps (computed in
//! percent, as Java does), the same column formats and Java's half-up rounding.

use hdrhistogram::Histogram;

/// The `.hgrm` text of `h`: `ticks_per_half_distance` (5 in HdrHistogram's tools) percentile
/// steps per halving of the distance to 100 %, values divided by `unit_ratio`.
pub fn percentile_distribution(
    h: &Histogram<u64>,
    ticks_per_half_distance: u32,
    unit_ratio: f64,
) -> String {
    let digits = h.sigfig() as usize;
    let ticks = ticks_per_half_distance.max(1) as f64;
    let mut out = format!(
        "{:>12} {:>14} {:>10} {:>14}\n\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    let total = h.len();
    if total > 0 {
        let mut level = 0.0_f64; // percent, as Java iterates
        let mut cum = 0u64;
        let mut last_value = 0u64;
        'values: for v in h.iter_recorded() {
            cum += v.count_at_value();
            last_value = v.value_iterated_to();
            loop {
                let current = (100.0 * cum as f64) / total as f64;
                if current < level {
                    break;
                }
                row(
                    &mut out,
                    last_value as f64 / unit_ratio,
                    digits,
                    level / 100.0,
                    cum,
                    true,
                );
                // Java's incrementIterationLevel.
                let halvings = ((100.0 / (100.0 - level)).ln() / 2.0_f64.ln()) as i64;
                let reporting_ticks = ticks * 2.0_f64.powi((halvings + 1) as i32);
                level += 100.0 / reporting_ticks;
                if cum >= total {
                    // Java's iterator ends after the first step at the last value ...
                    break 'values;
                }
            }
        }
        // ... plus one last step to 100 %.
        row(
            &mut out,
            last_value as f64 / unit_ratio,
            digits,
            1.0,
            total,
            false,
        );
    }
    let (mean, stdev) = java_mean_stdev(h);
    let (mean, stdev) = (mean / unit_ratio, stdev / unit_ratio);
    let max = if total == 0 {
        0.0
    } else {
        h.max() as f64 / unit_ratio
    };
    out.push_str(&format!(
        "#[Mean    = {:>12}, StdDeviation   = {:>12}]\n",
        half_up(mean, digits),
        half_up(stdev, digits)
    ));
    out.push_str(&format!(
        "#[Max     = {:>12}, Total count    = {:>12}]\n",
        half_up(max, digits),
        total
    ));
    out.push_str(&format!(
        "#[Buckets = {:>12}, SubBuckets     = {:>12}]\n",
        h.buckets(),
        sub_bucket_count(h.sigfig())
    ));
    out
}

/// Mean and standard deviation summed in Java's order (`getMean`, `getStdDeviation`), so the
/// last digits agree.
fn java_mean_stdev(h: &Histogram<u64>) -> (f64, f64) {
    let total = h.len();
    if total == 0 {
        return (0.0, 0.0);
    }
    let mut sum = 0.0_f64;
    for v in h.iter_recorded() {
        sum += h.median_equivalent(v.value_iterated_to()) as f64 * v.count_at_value() as f64;
    }
    let mean = sum / total as f64;
    let mut dev_total = 0.0_f64;
    for v in h.iter_recorded() {
        let d = h.median_equivalent(v.value_iterated_to()) as f64 - mean;
        dev_total += (d * d) * v.count_since_last_iteration() as f64;
    }
    (mean, (dev_total / total as f64).sqrt())
}

fn row(out: &mut String, value: f64, digits: usize, fraction: f64, count: u64, with_inverse: bool) {
    out.push_str(&format!(
        "{:>12} {:>2} {:>10}",
        half_up(value, digits),
        half_up(fraction, 12),
        count
    ));
    if with_inverse {
        out.push_str(&format!(" {:>14}", half_up(1.0 / (1.0 - fraction), 2)));
    }
    out.push('\n');
}

/// Java's sub-bucket count for `sigfig` significant digits.
fn sub_bucket_count(sigfig: u8) -> u64 {
    let largest_single_unit = 2.0 * 10f64.powi(sigfig as i32);
    let magnitude = largest_single_unit.log2().ceil() as u32;
    let half_magnitude = magnitude.max(1) - 1;
    1u64 << (half_magnitude + 1)
}

/// `x` with `decimals` decimals as Java's `Formatter` prints it: half-up rounding of the
/// shortest decimal representation (Rust's `{:.N}` rounds the exact binary value half-to-even,
/// which differs on ties). Infinity and NaN as Java prints them.
pub fn half_up(x: f64, decimals: usize) -> String {
    if x.is_nan() {
        return "NaN".into();
    }
    if x.is_infinite() {
        return if x > 0.0 {
            "Infinity".into()
        } else {
            "-Infinity".into()
        };
    }
    // Java's Formatter rounds the shortest decimal that identifies the double (the digits of
    // Double.toString), not its exact binary value; Rust's Display gives those digits, never
    // with an exponent.
    let shortest = format!("{}", x.abs());
    let (int_part, frac_part) = shortest.split_once('.').unwrap_or((&shortest, ""));
    let mut digits: Vec<u8> = int_part
        .bytes()
        .chain(
            frac_part
                .bytes()
                .chain(std::iter::repeat(b'0'))
                .take(decimals),
        )
        .map(|b| b - b'0')
        .collect();
    let round_up = frac_part
        .as_bytes()
        .get(decimals)
        .is_some_and(|&b| b >= b'5');
    if round_up {
        let mut i = digits.len();
        loop {
            if i == 0 {
                digits.insert(0, 1);
                break;
            }
            i -= 1;
            if digits[i] == 9 {
                digits[i] = 0;
            } else {
                digits[i] += 1;
                break;
            }
        }
    }
    let int_len = digits.len() - decimals;
    let mut s = String::with_capacity(digits.len() + 2);
    let negative = x.is_sign_negative() && digits.iter().any(|&d| d != 0);
    if negative {
        s.push('-');
    }
    for (k, d) in digits.iter().enumerate() {
        if k == int_len && decimals > 0 {
            s.push('.');
        }
        s.push((b'0' + d) as char);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_up_rounds_ties_up_like_java() {
        assert_eq!(half_up(0.0625, 3), "0.063"); // exact tie: Rust's {:.3} gives 0.062
        assert_eq!(half_up(2.5, 0), "3");
        assert_eq!(half_up(0.1, 12), "0.100000000000");
        assert_eq!(half_up(9.9996, 3), "10.000");
        assert_eq!(half_up(-1.25, 1), "-1.3");
        assert_eq!(half_up(1.0, 2), "1.00");
        assert_eq!(half_up(0.0, 3), "0.000");
        // 99.97802734375 % / 100: the double is just below ...4375, its shortest form is not.
        assert_eq!(half_up(99.97802734375 / 100.0, 12), "0.999780273438");
        assert_eq!(half_up(12099583.0 / 1000.0, 3), "12099.583");
        assert_eq!(half_up(1e-7, 3), "0.000");
    }

    #[test]
    fn sub_buckets_as_java() {
        assert_eq!(sub_bucket_count(3), 2048);
        assert_eq!(sub_bucket_count(2), 256);
        assert_eq!(sub_bucket_count(1), 32);
    }
}
