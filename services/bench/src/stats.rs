//! Percentiles, and an HDR-style latency-by-percentile plot.

use serde::Serialize;

/// Latency percentiles of one set of samples, in ns.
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
    /// Largest sample.
    pub max_ns: u64,
}

/// The value at quantile `q` (0..=1) of sorted samples: the smallest sample with at least
/// `q` of all samples at or below it (nearest rank).
pub fn quantile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Sorts `samples` in place and returns their percentiles.
pub fn percentiles(samples: &mut [u64]) -> Percentiles {
    samples.sort_unstable();
    Percentiles {
        samples: samples.len() as u64,
        p50_ns: quantile(samples, 0.50),
        p90_ns: quantile(samples, 0.90),
        p99_ns: quantile(samples, 0.99),
        p999_ns: quantile(samples, 0.999),
        max_ns: samples.last().copied().unwrap_or(0),
    }
}

/// One curve of [`hdr_svg`]: a label and its sorted samples in ns.
pub struct Curve<'a> {
    /// Legend text.
    pub label: String,
    /// Samples, sorted ascending.
    pub sorted: &'a [u64],
}

/// An SVG plot of latency against percentile in the HdrHistogram style: the x axis is
/// 1 / (1 - percentile) on a log scale (50 %, 90 %, 99 %, 99.9 %, ...), the y axis latency
/// in µs on a log scale, one curve per transport.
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
        let n = c.sorted.len();
        if n == 0 {
            continue;
        }
        let mut points = String::new();
        // At most ~400 points per curve, spaced evenly in log(1 / (1 - q)).
        let steps = 400;
        for j in 0..=steps {
            let x = max_x * f64::from(j) / f64::from(steps);
            let q = 1.0 - 10f64.powf(-x);
            let v = quantile(c.sorted, q.min(1.0)) as f64 / 1000.0;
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

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<u64> = (1..=1000).rev().collect();
        let p = percentiles(&mut v);
        assert_eq!(
            (p.samples, p.p50_ns, p.p90_ns, p.p99_ns, p.p999_ns, p.max_ns),
            (1000, 500, 900, 990, 999, 1000)
        );
        assert_eq!(percentiles(&mut []), Percentiles::default());
        assert_eq!(quantile(&[7], 0.999), 7);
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
