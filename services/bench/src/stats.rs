//! Percentiles from an HdrHistogram ([`hdrhistogram`], 3 significant figures), and an
//! HDR-style latency-by-percentile plot.
//!
//! Precision: a percentile is the top of the histogram bucket that holds the sample of that
//! nearest rank, so it is at or above that sample by less than 1/1024 of it (0.1 %; values
//! below 2048 ns are exact), and never above the largest sample. The largest sample is
//! exact.

use hdrhistogram::Histogram;
use serde::Serialize;

/// Significant figures of the histograms: a value is resolved to 1/1024 of itself.
pub const SIGNIFICANT_FIGURES: u8 = 3;

/// Latency percentiles of one set of samples, in ns (see the [module](self) for their
/// precision).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Percentiles {
    /// Number of samples.
    pub samples: u64,
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest sample (exact).
    pub max_ns: u64,
}

/// A histogram of `samples` (any order) at [`SIGNIFICANT_FIGURES`], sized for their largest.
pub fn histogram(samples: &[u64]) -> Histogram<u64> {
    let max = samples.iter().copied().max().unwrap_or(0);
    // Bounds 1..=max(max, 2) with 3 figures are always valid (high >= 2 * low): the only
    // error new_with_max can return cannot happen here.
    #[allow(clippy::expect_used)]
    let mut h = Histogram::<u64>::new_with_max(max.max(2), SIGNIFICANT_FIGURES)
        .expect("bounds 1..=max(max, 2) at 3 significant figures are valid");
    for &v in samples {
        // Every sample is within the bounds, so none is clamped.
        h.saturating_record(v);
    }
    h
}

/// The percentiles of `samples` (any order; all zero for no sample).
pub fn percentiles(samples: &[u64]) -> Percentiles {
    let Some(&max_ns) = samples.iter().max() else {
        return Percentiles::default();
    };
    let h = histogram(samples);
    let at = |q: f64| h.value_at_quantile(q).min(max_ns);
    Percentiles {
        samples: samples.len() as u64,
        p50_ns: at(0.50),
        p90_ns: at(0.90),
        p99_ns: at(0.99),
        p999_ns: at(0.999),
        max_ns,
    }
}

/// One curve of [`hdr_svg`]: a label and its samples in ns.
pub struct Curve<'a> {
    /// Legend text.
    pub label: String,
    /// Samples in ns, in any order.
    pub sorted: &'a [u64],
}

/// An SVG plot of latency against percentile in the HdrHistogram style: the x axis is
/// 1 / (1 - percentile) on a log scale (50 %, 90 %, 99 %, 99.9 %, ...), the y axis latency
/// in µs on a log scale, one curve per transport, read from each curve's [`histogram`].
pub fn hdr_svg(title: &str, curves: &[Curve<'_>]) -> String {
    const W: f64 = 900.0;
    const H: f64 = 560.0;
    const L: f64 = 80.0;
    const R: f64 = 230.0;
    const T: f64 = 50.0;
    const B: f64 = 60.0;
    let colours = [
        "#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666",
    ];
    let max_x = curves
        .iter()
        .map(|c| (c.sorted.len().max(2) as f64).log10())
        .fold(1.0f64, f64::max)
        .ceil()
        .max(1.0);
    let all = curves.iter().flat_map(|c| c.sorted.iter().copied());
    let lo_us = all.clone().filter(|&v| v > 0).min().unwrap_or(1) as f64 / 1000.0;
    let hi_us = all.max().unwrap_or(1000) as f64 / 1000.0;
    let y_min = lo_us.max(1e-3).log10().floor();
    let y_max = hi_us.max(lo_us * 10.0).log10().ceil();
    let px = |x: f64| L + (x / max_x) * (W - L - R);
    let py = |us: f64| {
        let v = us.max(1e-3).log10();
        H - B - (v - y_min) / (y_max - y_min).max(1e-9) * (H - T - B)
    };
    let mut s = String::new();
    s.push_str(&format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{}\" y=\"28\" font-size=\"16\" text-anchor=\"middle\">{}</text>\n",
        (W - R + L) / 2.0,
        xml(title)
    ));
    for k in 0..=(max_x as i32) {
        let x = px(f64::from(k));
        let label = match k {
            0 => "0%".to_string(),
            _ => format!("{}%", 100.0 - 100.0 / 10f64.powi(k)),
        };
        s.push_str(&format!(
            "<line x1=\"{x}\" y1=\"{T}\" x2=\"{x}\" y2=\"{}\" stroke=\"#ddd\"/><text x=\"{x}\" y=\"{}\" text-anchor=\"middle\">{label}</text>\n",
            H - B,
            H - B + 18.0
        ));
    }
    for e in (y_min as i32)..=(y_max as i32) {
        let us = 10f64.powi(e);
        let y = py(us);
        s.push_str(&format!(
            "<line x1=\"{L}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{}\" text-anchor=\"end\">{us} µs</text>\n",
            W - R,
            L - 6.0,
            y + 4.0
        ));
    }
    s.push_str(&format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">percentile</text>\n<text x=\"18\" y=\"{}\" transform=\"rotate(-90 18 {})\" text-anchor=\"middle\">one-way latency</text>\n",
        (W - R + L) / 2.0,
        H - 18.0,
        H / 2.0,
        H / 2.0
    ));
    for (i, c) in curves.iter().enumerate() {
        let colour = colours[i % colours.len()];
        if c.sorted.is_empty() {
            continue;
        }
        let h = histogram(c.sorted);
        let max_ns = c.sorted.iter().copied().max().unwrap_or(0);
        let mut points = String::new();
        // At most ~400 points per curve, spaced evenly in log(1 / (1 - q)).
        let steps = 400;
        for j in 0..=steps {
            let x = max_x * f64::from(j) / f64::from(steps);
            let q = 1.0 - 10f64.powf(-x);
            let v = h.value_at_quantile(q.min(1.0)).min(max_ns) as f64 / 1000.0;
            points.push_str(&format!("{:.1},{:.1} ", px(x), py(v)));
        }
        s.push_str(&format!(
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\" points=\"{points}\"/>\n<rect x=\"{}\" y=\"{}\" width=\"14\" height=\"4\" fill=\"{colour}\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
            W - R + 16.0,
            T + 18.0 * i as f64 + 6.0,
            W - R + 36.0,
            T + 18.0 * i as f64 + 12.0,
            xml(&c.label)
        ));
    }
    s.push_str("</svg>\n");
    s
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod test {
    use super::*;

    /// The nearest-rank sample of quantile `q` of sorted `v`.
    fn nearest_rank(v: &[u64], q: f64) -> u64 {
        let rank = (q * v.len() as f64).ceil() as usize;
        v[rank.clamp(1, v.len()) - 1]
    }

    #[test]
    fn percentiles_are_the_nearest_rank_within_a_thousandth() {
        // Below 2048 ns every value has its own bucket: exact.
        let v: Vec<u64> = (1..=1000).rev().collect();
        let p = percentiles(&v);
        assert_eq!(
            (p.samples, p.p50_ns, p.p90_ns, p.p99_ns, p.p999_ns, p.max_ns),
            (1000, 500, 900, 990, 999, 1000)
        );
        // Latencies from 1 µs to ~100 ms, spread over the decades, in no order.
        let mut v: Vec<u64> = (0..20_000u64)
            .map(|i| 1_000 + (i * 7_919 % 20_000).pow(3) / 80_000)
            .collect();
        let p = percentiles(&v);
        v.sort_unstable();
        for (q, got) in [
            (0.5, p.p50_ns),
            (0.9, p.p90_ns),
            (0.99, p.p99_ns),
            (0.999, p.p999_ns),
        ] {
            let exact = nearest_rank(&v, q);
            assert!(
                got >= exact && got - exact <= exact / 1024,
                "q {q}: {got} ns against the sample {exact} ns"
            );
        }
        assert_eq!(p.max_ns, *v.last().unwrap());
        assert!(p.p999_ns <= p.max_ns);
    }

    #[test]
    fn no_sample_one_sample_and_zeros() {
        assert_eq!(percentiles(&[]), Percentiles::default());
        let p = percentiles(&[123_456_789]);
        assert_eq!(
            (p.samples, p.p50_ns, p.p999_ns, p.max_ns),
            (1, 123_456_789, 123_456_789, 123_456_789)
        );
        let p = percentiles(&[0, 0, 0, 1]);
        assert_eq!((p.samples, p.p50_ns, p.max_ns), (4, 0, 1));
        assert_eq!(percentiles(&[u64::MAX]).max_ns, u64::MAX);
    }

    #[test]
    fn the_plot_has_one_curve_per_transport() {
        let a: Vec<u64> = (1..=1000).map(|v| v * 100).collect();
        let b: Vec<u64> = (1..=1000).map(|v| v * 1000).collect();
        let svg = hdr_svg(
            "t",
            &[
                Curve {
                    label: "a".into(),
                    sorted: &a,
                },
                Curve {
                    label: "b<&>".into(),
                    sorted: &b,
                },
            ],
        );
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(svg.contains("b&lt;&amp;&gt;"));
        assert!(svg.ends_with("</svg>\n"));
    }
}
