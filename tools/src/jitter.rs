//! Latency histograms as cyclictest and LinuxCNC's latency-histogram show them: fixed-width
//! bins, an overflow count, percentiles; drawn as ASCII, as SVG, and written (and read) in
//! cyclictest's `-h` histogram format so its plotting scripts work. Pure: no I/O.

use std::fmt::Write as _;

/// A histogram of values in µs: `bins` bins of `bin_us` from 0; values at or above the last bin's
/// end count as overflows (negative values count in bin 0, as cyclictest clamps them).
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// Bin width, µs.
    pub bin_us: f64,
    /// Counts per bin.
    pub counts: Vec<u64>,
    /// Values beyond the last bin.
    pub overflows: u64,
    /// Smallest and largest value, µs, and their sum (for the mean).
    pub min: f64,
    /// See `min`.
    pub max: f64,
    sum: f64,
    /// Values added.
    pub n: u64,
}

impl Histogram {
    /// Empty, `bins` bins of `bin_us` µs.
    pub fn new(bin_us: f64, bins: usize) -> Self {
        Self {
            bin_us,
            counts: vec![0; bins.max(1)],
            overflows: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            sum: 0.0,
            n: 0,
        }
    }

    /// Of `values` (µs).
    pub fn of(values: &[f64], bin_us: f64, bins: usize) -> Self {
        let mut h = Self::new(bin_us, bins);
        for v in values {
            h.add(*v);
        }
        h
    }

    /// Adds one value, µs.
    pub fn add(&mut self, v: f64) {
        let b = (v.max(0.0) / self.bin_us).floor();
        if b >= self.counts.len() as f64 {
            self.overflows += 1;
        } else {
            self.counts[b as usize] += 1;
        }
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        self.sum += v;
        self.n += 1;
    }

    /// The mean, µs (NaN when empty).
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.sum / self.n as f64
        }
    }

    /// The nearest-rank `p`-quantile (0 < p ≤ 1) at bin resolution: the upper edge of the bin that
    /// holds it; the maximum when it falls among the overflows. NaN when empty.
    pub fn percentile(&self, p: f64) -> f64 {
        if self.n == 0 {
            return f64::NAN;
        }
        let rank = ((p * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return (i + 1) as f64 * self.bin_us;
            }
        }
        self.max
    }
}

/// cyclictest's `-h` histogram output for `columns` (one per thread, same bin width, 1 µs in
/// cyclictest): `%06d` bin then one `%06lu` count per column, tab-separated, then the summary
/// lines cyclictest prints (`# Total:`, `# Min Latencies:`, `# Avg Latencies:`, `# Max
/// Latencies:`, `# Histogram Overflows:`), each with one `%05lu` value per column.
pub fn cyclictest_text(columns: &[&Histogram], comment: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {comment}");
    let _ = writeln!(s, "# Histogram");
    let bins = columns.iter().map(|h| h.counts.len()).max().unwrap_or(0);
    for b in 0..bins {
        let _ = write!(
            s,
            "{:06}",
            (b as f64 * columns.first().map_or(1.0, |h| h.bin_us)).round() as u64
        );
        for h in columns {
            let _ = write!(s, "\t{:06}", h.counts.get(b).copied().unwrap_or(0));
        }
        s.push('\n');
    }
    let line = |s: &mut String, name: &str, f: &dyn Fn(&Histogram) -> u64| {
        let _ = write!(s, "# {name}:");
        for h in columns {
            let _ = write!(s, " {:05}", f(h));
        }
        s.push('\n');
    };
    line(&mut s, "Total", &|h| h.n);
    line(&mut s, "Min Latencies", &|h| {
        if h.n == 0 {
            0
        } else {
            h.min.max(0.0).round() as u64
        }
    });
    line(&mut s, "Avg Latencies", &|h| {
        if h.n == 0 {
            0
        } else {
            h.mean().max(0.0).round() as u64
        }
    });
    line(&mut s, "Max Latencies", &|h| {
        if h.n == 0 {
            0
        } else {
            h.max.max(0.0).round() as u64
        }
    });
    line(&mut s, "Histogram Overflows", &|h| h.overflows);
    s
}

/// A histogram read back from cyclictest's `-h` format (ours or cyclictest's own).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CyclictestHist {
    /// Per data line: the bin (µs) and one count per column.
    pub bins: Vec<(u64, Vec<u64>)>,
    /// `# Total:` per column.
    pub total: Vec<u64>,
    /// `# Min Latencies:`, `# Avg Latencies:`, `# Max Latencies:` per column, µs.
    pub min: Vec<u64>,
    /// See `min`.
    pub avg: Vec<u64>,
    /// See `min`.
    pub max: Vec<u64>,
    /// `# Histogram Overflows:` per column.
    pub overflows: Vec<u64>,
}

/// Parses cyclictest's histogram output by its rules: data lines are whitespace-separated
/// integers (bin, then counts, the same number on every line); summary lines start with `# `
/// and a known name; other `#` lines are comments. Errors name the line.
pub fn parse_cyclictest(text: &str) -> Result<CyclictestHist, String> {
    let mut h = CyclictestHist {
        bins: Vec::new(),
        total: Vec::new(),
        min: Vec::new(),
        avg: Vec::new(),
        max: Vec::new(),
        overflows: Vec::new(),
    };
    let ints = |rest: &str, n: usize| -> Result<Vec<u64>, String> {
        rest.split_whitespace()
            .map(|w| {
                w.parse::<u64>()
                    .map_err(|_| format!("line {n}: '{w}' is not a count"))
            })
            .collect()
    };
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        if let Some(rest) = line.strip_prefix('#') {
            let rest = rest.trim();
            for (name, slot) in [
                ("Total:", &mut h.total),
                ("Min Latencies:", &mut h.min),
                ("Avg Latencies:", &mut h.avg),
                ("Max Latencies:", &mut h.max),
                ("Histogram Overflows:", &mut h.overflows),
            ] {
                if let Some(v) = rest.strip_prefix(name) {
                    *slot = ints(v, n)?;
                }
            }
            continue;
        }
        if line.trim().is_empty() {
            continue;
        }
        let v = ints(line, n)?;
        if v.len() < 2 {
            return Err(format!("line {n}: a bin and at least one count expected"));
        }
        if let Some((_, first)) = h.bins.first()
            && first.len() != v.len() - 1
        {
            return Err(format!(
                "line {n}: {} counts, the first line had {}",
                v.len() - 1,
                first.len()
            ));
        }
        h.bins.push((v[0], v[1..].to_vec()));
    }
    if h.bins.is_empty() {
        return Err("no histogram lines".into());
    }
    Ok(h)
}

impl CyclictestHist {
    /// Column `c` as a [`Histogram`], with the file's bin step.
    pub fn column(&self, c: usize) -> Histogram {
        let step = if self.bins.len() > 1 {
            (self.bins[1].0 - self.bins[0].0).max(1) as f64
        } else {
            1.0
        };
        let mut h = Histogram::new(step, self.bins.len());
        for (i, (_, counts)) in self.bins.iter().enumerate() {
            h.counts[i] = counts.get(c).copied().unwrap_or(0);
        }
        h.overflows = self.overflows.get(c).copied().unwrap_or(0);
        h.n = h.counts.iter().sum::<u64>() + h.overflows;
        h.min = self.min.get(c).copied().unwrap_or(0) as f64;
        h.max = self.max.get(c).copied().unwrap_or(0) as f64;
        h.sum = self.avg.get(c).copied().unwrap_or(0) as f64 * h.n as f64;
        h
    }
}

/// An ASCII histogram: one row per non-empty bin group, bar length on a log scale so the rare
/// tail stays visible; at most `rows` rows (bins merged evenly).
pub fn ascii(h: &Histogram, rows: usize, width: usize) -> String {
    let mut s = String::new();
    let last = h.counts.iter().rposition(|c| *c > 0).map_or(0, |i| i + 1);
    if last == 0 && h.overflows == 0 {
        return "(no samples)\n".into();
    }
    let group = last.div_ceil(rows.max(1)).max(1);
    let merged: Vec<(f64, u64)> = (0..last)
        .step_by(group)
        .map(|i| {
            (
                i as f64 * h.bin_us,
                h.counts[i..(i + group).min(last)].iter().sum(),
            )
        })
        .collect();
    let top = merged
        .iter()
        .map(|m| m.1)
        .chain([h.overflows])
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let bar = |c: u64| {
        if c == 0 {
            0
        } else {
            (((c as f64).ln_1p() / top.ln_1p()) * width as f64)
                .round()
                .max(1.0) as usize
        }
    };
    for (from, c) in &merged {
        let _ = writeln!(s, "{:>8.0} µs {:>9} {}", from, c, "#".repeat(bar(*c)));
    }
    if h.overflows > 0 {
        let _ = writeln!(
            s,
            "{:>8} µs {:>9} {}",
            format!("≥{:.0}", h.counts.len() as f64 * h.bin_us),
            h.overflows,
            "#".repeat(bar(h.overflows))
        );
    }
    s
}

/// An SVG picture of one or more histograms, log latency against log count (one coloured step
/// line each: the common body and the rare tail both show), with p50 / p99 / max in the legend.
pub fn svg(title: &str, series: &[(&str, &Histogram)]) -> String {
    let (w, h, left, right, top, bottom) = (900.0, 480.0, 70.0, 20.0, 50.0, 60.0);
    let colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];
    let xmax = series
        .iter()
        .map(|(_, s)| s.counts.iter().rposition(|c| *c > 0).map_or(1, |i| i + 2) as f64 * s.bin_us)
        .fold(1.0, f64::max);
    let cmax = series
        .iter()
        .flat_map(|(_, s)| s.counts.iter())
        .copied()
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let decades = cmax.log10().ceil().max(1.0);
    let xdec = xmax.log10().ceil().max(1.0);
    let x = |us: f64| left + (us.max(1.0).log10() / xdec) * (w - left - right);
    let y = |c: f64| {
        if c <= 0.0 {
            h - bottom
        } else {
            h - bottom - (c.log10() + 0.3) / (decades + 0.3) * (h - top - bottom)
        }
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="24" font-size="15" text-anchor="middle">{}</text>"#,
        w / 2.0,
        xml(title)
    );
    // Axes, ticks: x in µs, y in decades of counts.
    let _ = writeln!(
        s,
        r#"<path d="M{left},{top} V{} H{}" stroke="black" fill="none"/>"#,
        h - bottom,
        w - right
    );
    for d in 0..=xdec as i32 {
        let us = 10f64.powi(d);
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{}" text-anchor="middle">{}</text><path d="M{:.1},{top} V{}" stroke="#eee"/>"##,
            x(us),
            h - bottom + 16.0,
            us,
            x(us),
            h - bottom
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">latency, µs (log)</text>"#,
        (left + w - right) / 2.0,
        h - 18.0
    );
    for d in 0..=decades as i32 {
        let c = 10f64.powi(d);
        let _ = writeln!(
            s,
            r##"<text x="{}" y="{:.1}" text-anchor="end">{}</text><path d="M{left},{:.1} H{}" stroke="#ddd"/>"##,
            left - 6.0,
            y(c) + 4.0,
            c,
            y(c),
            w - right
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="18" y="{}" transform="rotate(-90 18 {})" text-anchor="middle">cycles (log)</text>"#,
        (top + h - bottom) / 2.0,
        (top + h - bottom) / 2.0
    );
    for (k, (name, hist)) in series.iter().enumerate() {
        let colour = colours[k % colours.len()];
        // A step line; runs of equal counts (the empty tail, mostly) are one segment.
        let mut d = format!("M{:.1},{:.1}", x(hist.bin_us), y(0.0));
        let mut i = 0;
        while i < hist.counts.len() {
            let c = hist.counts[i];
            let mut end = i + 1;
            while end < hist.counts.len() && hist.counts[end] == c {
                end += 1;
            }
            let (x0, x1) = (x(i as f64 * hist.bin_us), x(end as f64 * hist.bin_us));
            if x0 > w - right {
                break;
            }
            let _ = write!(
                d,
                " L{x0:.1},{:.1} L{x1:.1},{:.1}",
                y(c as f64),
                y(c as f64)
            );
            i = end;
        }
        let _ = writeln!(
            s,
            r#"<path d="{d}" stroke="{colour}" fill="none" stroke-width="1.5"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" fill="{colour}" text-anchor="end">{}: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs, {} samples{}</text>"#,
            w - right - 6.0,
            top + 16.0 * (k as f64 + 1.0),
            xml(name),
            hist.percentile(0.5),
            hist.percentile(0.99),
            hist.max,
            hist.n,
            if hist.overflows > 0 {
                format!(
                    ", {} over {:.0} µs",
                    hist.overflows,
                    hist.counts.len() as f64 * hist.bin_us
                )
            } else {
                String::new()
            }
        );
    }
    s.push_str("</svg>\n");
    s
}

fn xml(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_stream_has_the_known_percentiles() {
        // 1000 samples, 0.5 .. 999.5 µs: one per 1-µs bin.
        let v: Vec<f64> = (0..1000).map(|i| i as f64 + 0.5).collect();
        let h = Histogram::of(&v, 1.0, 2000);
        assert_eq!(
            (h.percentile(0.5), h.percentile(0.99), h.percentile(0.999)),
            (500.0, 990.0, 999.0)
        );
        assert_eq!(
            (h.min, h.max, h.mean(), h.n, h.overflows),
            (0.5, 999.5, 500.0, 1000, 0)
        );
        // A tail beyond the histogram counts as overflows; the top percentile is then the max.
        let mut h = Histogram::of(&v, 1.0, 500);
        assert_eq!(h.overflows, 500);
        h.add(5000.0);
        assert_eq!(h.percentile(1.0), 5000.0);
    }

    #[test]
    fn the_cyclictest_file_round_trips_by_the_format_rules() {
        let a = Histogram::of(&[3.2, 3.9, 7.0, 12_000.0], 1.0, 100);
        let b = Histogram::of(&[1.0, 2.0], 1.0, 100);
        let text = cyclictest_text(&[&a, &b], "hubo jitter: wake-up latency of hubod");
        // Data lines: six-digit bin, tab, six-digit counts.
        let line3 = text.lines().find(|l| l.starts_with("000003")).unwrap();
        assert_eq!(line3, "000003\t000002\t000000");
        let p = parse_cyclictest(&text).unwrap();
        assert_eq!(p.bins.len(), 100);
        assert_eq!(
            (
                p.total.clone(),
                p.overflows.clone(),
                p.max.clone(),
                p.min.clone()
            ),
            (vec![4, 2], vec![1, 0], vec![12_000, 2], vec![3, 1])
        );
        assert_eq!(p.column(0).counts, a.counts);
        assert!(
            parse_cyclictest("000001 000002\n000002 x\n")
                .unwrap_err()
                .contains("line 2")
        );
        assert!(
            parse_cyclictest("000001 000002\n000002 1 2\n")
                .unwrap_err()
                .contains("line 2")
        );
    }

    #[test]
    fn pictures_show_every_series() {
        let a = Histogram::of(&[10.0, 20.0, 20.0, 300.0], 5.0, 200);
        let text = ascii(&a, 10, 40);
        assert!(text.contains("#") && text.lines().count() <= 11, "{text}");
        let s = svg("t < u", &[("hubod", &a), ("cyclictest", &a)]);
        assert!(s.starts_with("<svg") && s.contains("t &lt; u") && s.contains("cyclictest: p50"));
    }
}
