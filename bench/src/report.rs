//! The text table and the SVG plot of a set of results.

use std::fmt::Write as _;

use crate::{Mode, TransportResult};

/// `64 B`, `4 KiB`, `1 MiB`, `1500 B`.
pub(crate) fn bytes_label(b: usize) -> String {
    if b >= 1 << 20 && b.is_multiple_of(1 << 20) {
        format!("{} MiB", b >> 20)
    } else if b >= 1 << 10 && b.is_multiple_of(1 << 10) {
        format!("{} KiB", b >> 10)
    } else {
        format!("{b} B")
    }
}

/// Nanoseconds as microseconds with 3 significant digits or so.
pub(crate) fn us(ns: u64) -> String {
    let v = ns as f64 / 1000.0;
    if v < 10.0 {
        format!("{v:.2}")
    } else if v < 1000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

/// The results as a fixed-width text table, one row per case, latencies in µs.
///
/// Columns: transport, wait, mode, payload; one-way (timestamp → delivered) p50, p90, p99,
/// p99.9, max; `read p50` (timestamp → payload read by the receiver); round trip p50 and p99;
/// exchanges per second; CPU time of both processes per exchange (µs).
pub fn table(results: &[TransportResult]) -> String {
    let header = [
        "transport",
        "wait",
        "mode",
        "payload",
        "1w p50",
        "p90",
        "p99",
        "p99.9",
        "max",
        "read p50",
        "rtt p50",
        "rtt p99",
        "msg/s",
        "cpu/msg",
    ];
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            vec![
                r.transport.to_string(),
                r.wait.to_string(),
                r.mode.to_string(),
                bytes_label(r.payload_bytes),
                us(r.one_way.p50_ns),
                us(r.one_way.p90_ns),
                us(r.one_way.p99_ns),
                us(r.one_way.p999_ns),
                us(r.one_way.max_ns),
                us(r.one_way_read.p50_ns),
                us(r.round_trip.p50_ns),
                us(r.round_trip.p99_ns),
                format!("{:.0}", r.messages_per_s),
                format!("{:.2}", r.cpu_ns_per_msg / 1000.0),
            ]
        })
        .collect();
    let mut out = table_text(&header, &rows, 3);
    out.push_str(
        "latencies in µs; 1w = one way (timestamp written -> message delivered), read = until the \
         receiver has read the payload, rtt = until the answer is back; cpu/msg = µs of CPU of \
         both processes per exchange\n",
    );
    out
}

/// A fixed-width text table: the header, a rule, the rows; the first `left` columns
/// left-aligned, the rest right-aligned.
pub(crate) fn table_text(header: &[&str], rows: &[Vec<String>], left: usize) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: &[String]| {
        let mut s = String::new();
        for (i, (cell, w)) in cells.iter().zip(&widths).enumerate() {
            if i > 0 {
                s.push_str("  ");
            }
            let pad = w - cell.chars().count();
            if i < left {
                s.push_str(cell);
                s.push_str(&" ".repeat(pad));
            } else {
                s.push_str(&" ".repeat(pad));
                s.push_str(cell);
            }
        }
        s.trim_end().to_string()
    };
    let mut out = String::new();
    out.push_str(&line(
        &header.iter().map(|h| h.to_string()).collect::<Vec<_>>(),
    ));
    out.push('\n');
    let total: usize = widths.iter().sum::<usize>() + 2 * (widths.len() - 1);
    out.push_str(&"-".repeat(total));
    out.push('\n');
    for row in rows {
        out.push_str(&line(row));
        out.push('\n');
    }
    out
}

pub(crate) fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A colour family of the plots: blue for iceoryx2, orange for Unix sockets, green for TCP
/// (and the in-process game), grey for the futex floor, purple for Zenoh.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Palette {
    Blue,
    Orange,
    Green,
    Grey,
    Purple,
}

impl Palette {
    /// Shade n (dark to light; the n-th wait strategy of a transport gets the n-th shade).
    pub(crate) fn shade(self, n: usize) -> &'static str {
        const BLUE: [&str; 4] = ["#08306b", "#2171b5", "#6baed6", "#9ecae1"];
        const ORANGE: [&str; 4] = ["#7f2704", "#d94801", "#fd8d3c", "#fdae6b"];
        const GREEN: [&str; 4] = ["#00441b", "#238b45", "#74c476", "#a1d99b"];
        const GREY: [&str; 4] = ["#252525", "#636363", "#969696", "#bdbdbd"];
        const PURPLE: [&str; 4] = ["#3f007d", "#6a51a3", "#9e9ac8", "#bcbddc"];
        let shades = match self {
            Palette::Blue => BLUE,
            Palette::Orange => ORANGE,
            Palette::Green => GREEN,
            Palette::Grey => GREY,
            Palette::Purple => PURPLE,
        };
        shades[n % shades.len()]
    }
}

fn shade(t: crate::Transport, n: usize) -> &'static str {
    match t {
        crate::Transport::Iceoryx2 => Palette::Blue,
        crate::Transport::Uds => Palette::Orange,
        crate::Transport::Tcp => Palette::Green,
        crate::Transport::Futex => Palette::Grey,
    }
    .shade(n)
}

/// A line through `points` in `colour` (`dash`: extra attributes, e.g. a dash array).
pub(crate) fn polyline(points: &[(f64, f64)], colour: &str, dash: &str) -> String {
    let text: Vec<String> = points
        .iter()
        .map(|(x, y)| format!("{x:.1},{y:.1}"))
        .collect();
    format!(
        r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>"#,
        text.join(" ")
    )
}

/// An axis label for a power of ten of microseconds: `10 µs`, `1 ms`.
pub(crate) fn decade_label(us: f64) -> String {
    if us >= 1000.0 {
        format!("{} ms", us / 1000.0)
    } else {
        format!("{us} µs")
    }
}

/// A marker (circle, square, triangle, diamond) at (x, y).
pub(crate) fn marker(n: usize, x: f64, y: f64, colour: &str) -> String {
    match n % 4 {
        0 => format!(r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{colour}"/>"#),
        1 => format!(
            r#"<rect x="{:.1}" y="{:.1}" width="7" height="7" fill="{colour}"/>"#,
            x - 3.5,
            y - 3.5
        ),
        2 => format!(
            r#"<polygon points="{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}" fill="{colour}"/>"#,
            x,
            y - 4.5,
            x - 4.5,
            y + 3.5,
            x + 4.5,
            y + 3.5
        ),
        _ => format!(
            r#"<polygon points="{x:.1},{:.1} {:.1},{y:.1} {x:.1},{:.1} {:.1},{y:.1}" fill="{colour}"/>"#,
            y - 4.5,
            x + 4.5,
            y + 4.5,
            x - 4.5
        ),
    }
}

/// A log-log plot of latency against payload size: one line per transport/wait (and mode),
/// coloured by transport and marked by wait strategy; p50 solid with markers, p99 dashed.
/// One-way latency for one-way rows, round trip for round-trip rows. Hand-written SVG, no
/// dependencies.
pub fn svg_latency_vs_payload(results: &[TransportResult]) -> String {
    let (w, h) = (960.0f64, 600.0f64);
    let (ml, mr, mt, mb) = (80.0, 260.0, 50.0, 60.0);
    let (pw, ph) = (w - ml - mr, h - mt - mb);

    // Series in first-seen order, points sorted by payload.
    let mut series: Vec<(String, Vec<&TransportResult>)> = Vec::new();
    let mut styles: Vec<(&'static str, usize)> = Vec::new();
    for r in results {
        let metric = match r.mode {
            Mode::OneWay => "one-way",
            Mode::RoundTrip => "round trip",
        };
        let key = format!("{} {} ({metric})", r.transport, r.wait);
        match series.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(r),
            None => {
                let n = series
                    .iter()
                    .filter(|(_, v)| v[0].transport == r.transport)
                    .count();
                styles.push((shade(r.transport, n), n));
                series.push((key, vec![r]));
            }
        }
    }
    for (_, v) in &mut series {
        v.sort_by_key(|r| r.payload_bytes);
    }

    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">
<rect width="100%" height="100%" fill="white"/>
<text x="{}" y="24" text-anchor="middle" font-size="16">Latency against payload size (p50 solid, p99 dashed)</text>
"#,
        ml + pw / 2.0
    );
    if results.is_empty() {
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle">no results</text></svg>"#,
            w / 2.0,
            h / 2.0
        );
        return svg;
    }

    let lat_us = |ns: u64| (ns.max(1) as f64) / 1000.0;
    let sizes: Vec<f64> = results.iter().map(|r| r.payload_bytes as f64).collect();
    let (mut x0, mut x1) = (
        sizes.iter().cloned().fold(f64::INFINITY, f64::min).log2(),
        sizes.iter().cloned().fold(0.0, f64::max).log2(),
    );
    if x1 - x0 < 1.0 {
        x0 -= 1.0;
        x1 += 1.0;
    }
    let (x0, x1) = (x0 - 0.3, x1 + 0.3);
    let lows = results.iter().map(|r| lat_us(r.primary().p50_ns));
    let highs = results.iter().map(|r| lat_us(r.primary().p99_ns));
    let y0 = lows.fold(f64::INFINITY, f64::min).log10().floor();
    let mut y1 = highs.fold(0.0, f64::max).log10().ceil();
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let px = |bytes: f64| ml + (bytes.log2() - x0) / (x1 - x0) * pw;
    let py = |us: f64| mt + ph - (us.log10() - y0) / (y1 - y0) * ph;

    // Frame, grid and ticks.
    let _ = writeln!(
        svg,
        r##"<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="#333"/>"##
    );
    let mut ticks: Vec<usize> = results.iter().map(|r| r.payload_bytes).collect();
    ticks.sort_unstable();
    ticks.dedup();
    for t in ticks {
        let x = px(t as f64);
        let _ = writeln!(
            svg,
            r##"<line x1="{x:.1}" y1="{mt}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            mt + ph,
            mt + ph + 18.0,
            bytes_label(t)
        );
    }
    let mut d = y0 as i32;
    while d <= y1 as i32 {
        let v = 10f64.powi(d);
        let y = py(v);
        let label = decade_label(v);
        let _ = writeln!(
            svg,
            r##"<line x1="{ml}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{label}</text>"##,
            ml + pw,
            ml - 6.0,
            y + 4.0
        );
        d += 1;
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">payload (bytes, log scale)</text>
<text x="18" y="{:.1}" text-anchor="middle" transform="rotate(-90 18 {:.1})">latency (log scale)</text>"#,
        ml + pw / 2.0,
        h - 14.0,
        mt + ph / 2.0,
        mt + ph / 2.0
    );

    // Lines and legend.
    for (i, ((name, rows), &(colour, n))) in series.iter().zip(&styles).enumerate() {
        for (dash, pick) in [("", 50u8), (r#" stroke-dasharray="6 4""#, 99u8)] {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .map(|r| {
                    let s = r.primary();
                    let ns = if pick == 50 { s.p50_ns } else { s.p99_ns };
                    (px(r.payload_bytes as f64), py(lat_us(ns)))
                })
                .collect();
            let _ = writeln!(svg, "{}", polyline(&points, colour, dash));
            if pick == 50 {
                for &(x, y) in &points {
                    let _ = writeln!(svg, "{}", marker(n, x, y, colour));
                }
            }
        }
        let ly = mt + 10.0 + i as f64 * 20.0;
        let lx = ml + pw + 16.0;
        let _ = writeln!(
            svg,
            r#"<line x1="{lx}" y1="{ly}" x2="{:.1}" y2="{ly}" stroke="{colour}" stroke-width="2"/>{}<text x="{:.1}" y="{:.1}">{}</text>"#,
            lx + 24.0,
            marker(n, lx + 12.0, ly, colour),
            lx + 30.0,
            ly + 4.0,
            xml_escape(name)
        );
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LatencyStats, Transport, Wait};

    fn row(t: Transport, payload: usize, p50: u64) -> TransportResult {
        let s = LatencyStats {
            count: 10,
            min_ns: p50 / 2,
            p50_ns: p50,
            p90_ns: p50 * 2,
            p99_ns: p50 * 3,
            p999_ns: p50 * 4,
            max_ns: p50 * 5,
            mean_ns: p50 as f64,
        };
        TransportResult {
            transport: t,
            wait: Wait::Block,
            mode: Mode::OneWay,
            payload_bytes: payload,
            samples: 10,
            warmup: 1,
            pin: None,
            one_way: s,
            one_way_read: s,
            round_trip: s,
            elapsed_s: 0.001,
            messages_per_s: 10_000.0,
            cpu_runner_ns: 1000,
            cpu_peer_ns: 1000,
            cpu_ns_per_msg: 200.0,
        }
    }

    #[test]
    fn labels() {
        assert_eq!(bytes_label(64), "64 B");
        assert_eq!(bytes_label(4096), "4 KiB");
        assert_eq!(bytes_label(1 << 20), "1 MiB");
        assert_eq!(bytes_label(1500), "1500 B");
        assert_eq!(us(12_345), "12.3");
        assert_eq!(us(1_234), "1.23");
    }

    #[test]
    fn table_has_a_row_per_result() {
        let rows = [
            row(Transport::Iceoryx2, 64, 5_000),
            row(Transport::Uds, 1 << 20, 400_000),
        ];
        let t = table(&rows);
        assert_eq!(t.lines().count(), 2 + rows.len() + 1);
        assert!(t.contains("iceoryx2") && t.contains("1 MiB") && t.contains("400.0"));
    }

    #[test]
    fn svg_is_well_formed_enough() {
        let rows = [
            row(Transport::Iceoryx2, 64, 5_000),
            row(Transport::Iceoryx2, 1 << 20, 6_000),
            row(Transport::Uds, 64, 7_000),
            row(Transport::Uds, 1 << 20, 400_000),
        ];
        let svg = svg_latency_vs_payload(&rows);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 4);
        assert!(svg.contains("iceoryx2 block (one-way)") && svg.contains("1 MiB"));
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
        let empty = svg_latency_vs_payload(&[]);
        assert!(empty.contains("no results"));
    }
}
