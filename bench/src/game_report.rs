//! What `pegsim bench game` prints and draws from its results: the summary and hop tables,
//! and the two plots it writes next to game.json (the tick against the sensor frame size, one
//! line per transport and wait strategy; the tick's cumulative distribution per case).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::game::{tick_in_floors, GameResult, GameTransport, MemoryBandwidth, WakeFloor};
use crate::report::{bytes_label, decade_label, marker, polyline, table_text, us, xml_escape};
use pegsim_world::latency::HOPS;

/// The summary table: one row per case; the tick (also in units of the same run's one-way
/// wake-up `floors`), real-time factor, CPU per tick.
pub fn summary_table(results: &[GameResult], floors: &[WakeFloor]) -> String {
    let header = [
        "transport",
        "wait",
        "sensor",
        "games",
        "ticks",
        "tick p50",
        "p90",
        "p99",
        "max",
        "tick/floor",
        "lockstep p50",
        "RTF@10ms",
        "cpu/tick",
        "rusage/tick",
        "csw/tick",
        "minflt/tick",
        "world wake/tick",
        "in vain",
        "agents in vain",
        "by poll",
    ];
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            let t = r.hop("tick");
            vec![
                r.case_transport(),
                r.wait.clone(),
                bytes_label(r.sensor_bytes as usize),
                r.games.len().to_string(),
                r.games.iter().map(|g| g.ticks).sum::<u64>().to_string(),
                us(t.p50_ns),
                us(t.p90_ns),
                us(t.p99_ns),
                us(t.max_ns),
                tick_in_floors(r, floors).map_or("-".into(), |x| format!("{x:.1}×")),
                us(r.hop("lockstep").p50_ns),
                format!("{:.0}×", r.rtf_10ms),
                us(r.cpu_ns_per_tick as u64),
                r.rusage_cpu_ns_per_tick
                    .map_or("-".into(), |v| us(v as u64)),
                per_tick(r.rusage_csw_per_tick),
                per_tick(r.rusage_minflt_per_tick),
                per_tick(r.world_wakeups_per_tick),
                per_tick(r.world_vain_wakeups_per_tick),
                per_tick(r.agents_vain_wakeups_per_tick),
                r.advanced_by_poll.to_string(),
            ]
        })
        .collect();
    let mut out = table_text(&header, &rows, 3);
    out.push_str(
        "µs; tick = world starts tick k -> starts tick k+1 (whole loop); tick/floor = tick p50 over \
         the same run's one-way wake-up p50 of that transport (how many sequential wake-ups a \
         tick costs); lockstep = until every \
         command and the team state are in; RTF@10ms = ticks x 10 ms / wall time; cpu/tick = \
         CPU of every process per tick from the stamps (steady state), rusage = getrusage of \
         the children over the whole run (start-up included); csw = context switches and \
         minflt = minor page faults of the children per tick (getrusage, whole run); world \
         wake = times the world was woken per tick, in vain = of those, wake-ups after which it \
         still waited; agents in vain = the same for all four agents together, per tick; by \
         poll = ticks that moved on because a process polled instead of being woken (must be \
         0)\n",
    );
    out
}

/// The per-hop table: one row per case and hop, p50 / p90 / p99 / max in µs.
pub fn hop_table(results: &[GameResult]) -> String {
    let header = [
        "transport",
        "wait",
        "sensor",
        "hop",
        "samples",
        "p50",
        "p90",
        "p99",
        "max",
    ];
    let mut rows = Vec::new();
    for r in results {
        let by_agent = r
            .compute_by_agent
            .iter()
            .map(|(a, h)| (format!("compute {a}"), h));
        let hops = HOPS
            .iter()
            .filter_map(|&name| Some((name.to_string(), r.hops.get(name)?)));
        for (name, h) in hops.chain(by_agent) {
            rows.push(vec![
                r.case_transport(),
                r.wait.clone(),
                bytes_label(r.sensor_bytes as usize),
                name,
                h.count.to_string(),
                us(h.p50_ns),
                us(h.p90_ns),
                us(h.p99_ns),
                us(h.max_ns),
            ]);
        }
    }
    let mut out = table_text(&header, &rows, 4);
    out.push_str(
        "µs; hops as in pegsim_world::latency (per agent for observation .. command; \
         `compute <agent>` is one agent's alone)\n",
    );
    out
}

/// A per-tick count for the tables (`-` where there is none).
fn per_tick(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2}"))
}

/// What the frames cost against the machine's memory bandwidth: per frame size, the least time
/// to write and to read it at the bandwidth measured in the run, beside each case's measured
/// `sensor_read` median (the agent reading its frame whole). Empty without frames.
pub fn frame_cost_table(results: &[GameResult], memory: Option<&MemoryBandwidth>) -> String {
    let Some(m) = memory else {
        return String::new();
    };
    let header = [
        "case",
        "sensor",
        "write at bandwidth",
        "read at bandwidth",
        "sensor_read p50",
        "read / bandwidth",
    ];
    let rows: Vec<Vec<String>> = results
        .iter()
        .filter(|r| r.sensor_bytes > 0)
        .map(|r| {
            let read = r.hop("sensor_read").p50_ns as f64;
            let floor = m.read_ns(r.sensor_bytes);
            vec![
                format!("{} {}", r.case_transport(), r.wait),
                bytes_label(r.sensor_bytes as usize),
                us(m.write_ns(r.sensor_bytes) as u64),
                us(floor as u64),
                us(read as u64),
                format!("{:.1}×", read / floor),
            ]
        })
        .collect();
    let mut out = table_text(&header, &rows, 2);
    let _ = writeln!(
        out,
        "µs; memory bandwidth of this run with the frames' own code over {}: write {:.1} GB/s, \
         read {:.1} GB/s (main memory; a frame that still sits in a shared cache when the agent \
         reads it can beat it, ratio below 1×)",
        bytes_label(m.buffer_bytes as usize),
        m.write_gb_s,
        m.read_gb_s
    );
    out
}

/// Plot geometry shared by the two plots.
struct Frame {
    w: f64,
    h: f64,
    ml: f64,
    mt: f64,
    pw: f64,
    ph: f64,
}

impl Frame {
    fn new() -> Frame {
        let (w, h, ml, mr, mt, mb) = (960.0, 600.0, 80.0, 280.0, 50.0, 60.0);
        Frame {
            w,
            h,
            ml,
            mt,
            pw: w - ml - mr,
            ph: h - mt - mb,
        }
    }

    fn open(&self, title: &str) -> String {
        format!(
            r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">
<rect width="100%" height="100%" fill="white"/>
<text x="{}" y="24" text-anchor="middle" font-size="16">{}</text>
<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#333"/>
"##,
            self.ml + self.pw / 2.0,
            xml_escape(title),
            self.ml,
            self.mt,
            self.pw,
            self.ph,
            w = self.w,
            h = self.h,
        )
    }

    /// Log-scale latency axis (µs) on y from 10^y0 to 10^y1.
    fn y_log(&self, svg: &mut String, y0: f64, y1: f64) {
        let mut d = y0 as i32;
        while d <= y1 as i32 {
            let v = 10f64.powi(d);
            let y = self.mt + self.ph - (v.log10() - y0) / (y1 - y0) * self.ph;
            let label = decade_label(v);
            let _ = writeln!(
                svg,
                r##"<line x1="{}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{label}</text>"##,
                self.ml,
                self.ml + self.pw,
                self.ml - 6.0,
                y + 4.0
            );
            d += 1;
        }
    }

    fn legend(&self, svg: &mut String, i: usize, colour: &str, n: usize, name: &str, dash: &str) {
        let ly = self.mt + 10.0 + i as f64 * 20.0;
        let lx = self.ml + self.pw + 16.0;
        let _ = writeln!(
            svg,
            r#"<line x1="{lx}" y1="{ly}" x2="{:.1}" y2="{ly}" stroke="{colour}" stroke-width="2"{dash}/>{}<text x="{:.1}" y="{:.1}">{}</text>"#,
            lx + 24.0,
            marker(n, lx + 12.0, ly, colour),
            lx + 30.0,
            ly + 4.0,
            xml_escape(name)
        );
    }
}

fn decades(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v.max(0.001)), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let (y0, mut y1) = (lo.log10().floor(), hi.log10().ceil());
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    (y0, y1)
}

/// Tick latency (p50 solid, p99 dashed) against the sensor frame size, one line per
/// transport and wait strategy; the sizes are evenly spaced categories (0 has no logarithm).
pub fn svg_tick_vs_sensor(results: &[GameResult]) -> String {
    let f = Frame::new();
    let mut svg = f.open("Tick latency against sensor frame size (p50 solid, p99 dashed)");
    let mut sizes: Vec<u64> = results.iter().map(|r| r.sensor_bytes).collect();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.is_empty() {
        svg.push_str("</svg>\n");
        return svg;
    }
    let px = |b: u64| {
        let i = sizes.iter().position(|&s| s == b).unwrap_or(0) as f64;
        f.ml + (i + 0.5) / sizes.len() as f64 * f.pw
    };
    let (y0, y1) = decades(results.iter().flat_map(|r| {
        let t = r.hop("tick");
        [t.p50_ns as f64 / 1e3, t.p99_ns as f64 / 1e3]
    }));
    let py = |ns: u64| f.mt + f.ph - ((ns.max(1) as f64 / 1e3).log10() - y0) / (y1 - y0) * f.ph;
    f.y_log(&mut svg, y0, y1);
    for &s in &sizes {
        let x = px(s);
        let _ = writeln!(
            svg,
            r##"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            f.mt,
            f.mt + f.ph,
            f.mt + f.ph + 18.0,
            bytes_label(s as usize)
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">sensor frame per agent per tick</text>"#,
        f.ml + f.pw / 2.0,
        f.h - 14.0
    );
    let mut series: Vec<((GameTransport, String), Vec<&GameResult>)> = Vec::new();
    for r in results {
        // One line per transport, wait strategy and set of user's programs.
        let key = (r.transport, format!("{} {}", r.case_transport(), r.wait));
        match series.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(r),
            None => series.push((key, vec![r])),
        }
    }
    let mut per_transport: BTreeMap<GameTransport, usize> = BTreeMap::new();
    for (i, ((transport, name), mut rows)) in series.into_iter().enumerate() {
        rows.sort_by_key(|r| r.sensor_bytes);
        let n = *per_transport
            .entry(transport)
            .and_modify(|n| *n += 1)
            .or_insert(0);
        let colour = transport.palette().shade(n);
        for (dash, p99) in [("", false), (r#" stroke-dasharray="6 4""#, true)] {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .map(|r| {
                    let t = r.hop("tick");
                    (
                        px(r.sensor_bytes),
                        py(if p99 { t.p99_ns } else { t.p50_ns }),
                    )
                })
                .collect();
            let _ = writeln!(svg, "{}", polyline(&points, colour, dash));
            if !p99 {
                for &(x, y) in &points {
                    let _ = writeln!(svg, "{}", marker(n, x, y, colour));
                }
            }
        }
        f.legend(&mut svg, i, colour, n, &name, "");
    }
    svg.push_str("</svg>\n");
    svg
}

/// The cumulative distribution of the tick latency (log-scale x), one line per case of
/// `results` (draw one plot per sensor frame size to keep it legible).
pub fn svg_tick_cdf(results: &[GameResult], title: &str) -> String {
    let f = Frame::new();
    let mut svg = f.open(title);
    let (x0, x1) = decades(
        results
            .iter()
            .flat_map(|r| r.tick_cdf.iter().map(|&(ns, _)| ns as f64 / 1e3)),
    );
    let px = |ns: u64| f.ml + ((ns.max(1) as f64 / 1e3).log10() - x0) / (x1 - x0) * f.pw;
    let py = |q: f64| f.mt + f.ph - q * f.ph;
    let mut d = x0 as i32;
    while d <= x1 as i32 {
        let v = 10f64.powi(d);
        let x = px((v * 1e3) as u64);
        let label = decade_label(v);
        let _ = writeln!(
            svg,
            r##"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{label}</text>"##,
            f.mt,
            f.mt + f.ph,
            f.mt + f.ph + 18.0
        );
        d += 1;
    }
    for q in [0.0, 0.25, 0.5, 0.75, 0.9, 1.0] {
        let y = py(q);
        let _ = writeln!(
            svg,
            r##"<line x1="{}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" text-anchor="end">{q}</text>"##,
            f.ml,
            f.ml + f.pw,
            f.ml - 6.0,
            y + 4.0
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">tick latency (log scale)</text>
<text x="18" y="{:.1}" text-anchor="middle" transform="rotate(-90 18 {:.1})">fraction of ticks at or below</text>"#,
        f.ml + f.pw / 2.0,
        f.h - 14.0,
        f.mt + f.ph / 2.0,
        f.mt + f.ph / 2.0
    );
    let mut per_transport: BTreeMap<GameTransport, usize> = BTreeMap::new();
    for (i, r) in results.iter().enumerate() {
        let n = *per_transport
            .entry(r.transport)
            .and_modify(|n| *n += 1)
            .or_insert(0);
        let colour = r.transport.palette().shade(n);
        let dash = if n % 2 == 1 {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        let points: Vec<(f64, f64)> = r.tick_cdf.iter().map(|&(ns, q)| (px(ns), py(q))).collect();
        let _ = writeln!(svg, "{}", polyline(&points, colour, dash));
        f.legend(&mut svg, i, colour, n, &r.label(), dash);
    }
    svg.push_str("</svg>\n");
    svg
}
