//! The histogram figure of `pegsim study table1`: time to capture of the captured games per
//! sweep, by both readings of the paper's interception time, with the paper's eight values
//! marked. Drawing only; the figures it draws are computed in [`super`].

use crate::study::svg::{self, Anchor, Axes, Svg};

/// Counts per bin of width `bin` from 0.
fn bins(values: &[f64], bin: f64, count: usize) -> Vec<usize> {
    let mut out = vec![0; count];
    for v in values {
        if v.is_finite() && *v >= 0.0 {
            let k = ((v / bin).floor() as usize).min(count - 1);
            out[k] += 1;
        }
    }
    out
}

/// The histogram figure: interception time (reading A) and game time (reading B) of captured
/// games for each sweep, with the paper's eight values marked as ticks.
pub fn histogram_svg(series: &[(&str, &str, Vec<f64>, Vec<f64>)], paper: &[f64]) -> String {
    let max = series
        .iter()
        .flat_map(|s| s.2.iter().chain(&s.3))
        .chain(paper)
        .copied()
        .filter(|v| v.is_finite())
        .fold(26.0_f64, f64::max);
    let bin = 1.0;
    let count = (max / bin).floor() as usize + 1;
    let x_range = [0.0, count as f64 * bin];
    let (width, left, panel_h, gap, top) = (820.0, 80.0, 230.0, 80.0, 70.0);
    let height = top + 2.0 * (panel_h + gap) + 10.0;
    let mut doc = Svg::new(width, height);
    doc.text(
        [width / 2.0, 22.0],
        15.0,
        Anchor::Middle,
        "Paper scenario: time to capture, captured games, 1 s bins",
    );
    let mut entries: Vec<(&str, &str)> = series.iter().map(|s| (s.1, s.0)).collect();
    entries.push((
        svg::REFERENCE_COLOUR,
        "paper's Table 1 (8 published values, ticks)",
    ));
    svg::legend(&mut doc, [left, 46.0], &entries);
    let (lo, hi) = paper
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    for (k, (title, pick)) in [
        (
            "A: interception time, first detection → capture (s)",
            0usize,
        ),
        ("B: whole game time, start → capture (s)", 1usize),
    ]
    .iter()
    .enumerate()
    {
        let counts: Vec<Vec<usize>> = series
            .iter()
            .map(|s| bins(if *pick == 0 { &s.2 } else { &s.3 }, bin, count))
            .collect();
        let y_max = counts
            .iter()
            .flat_map(|c| c.iter().copied())
            .max()
            .unwrap_or(1)
            .max(1) as f64
            * 1.08;
        let axes = Axes {
            area: [
                left,
                top + k as f64 * (panel_h + gap) + 12.0,
                width - left - 30.0,
                panel_h,
            ],
            x: x_range,
            y: [0.0, y_max],
        };
        if lo.is_finite() && hi > lo {
            let (x0, x1) = (axes.px(lo), axes.px(hi));
            doc.rect(
                [x0, axes.area[1], x1 - x0, axes.area[3]],
                svg::REFERENCE_COLOUR,
                None,
                " fill-opacity=\"0.06\"",
            );
        }
        axes.draw(
            &mut doc,
            &svg::nice_ticks(x_range[0], x_range[1], 10),
            &svg::nice_ticks(0.0, y_max, 5),
            title,
            "games",
        );
        for (s, c) in series.iter().zip(&counts) {
            let mut pts = vec![axes.p(0.0, 0.0)];
            for (i, n) in c.iter().enumerate() {
                let (x0, x1) = (i as f64 * bin, (i + 1) as f64 * bin);
                pts.push(axes.p(x0, *n as f64));
                pts.push(axes.p(x1, *n as f64));
            }
            pts.push(axes.p(x_range[1], 0.0));
            doc.polygon_fill(&pts, s.1, 0.15);
            doc.path(&pts, true, s.1, 1.6, "none");
        }
        for v in paper {
            let x = axes.px(*v);
            let base = axes.area[1] + axes.area[3];
            doc.line([x, base], [x, base - 14.0], svg::REFERENCE_COLOUR, 2.2, "");
        }
        doc.text_styled(
            [axes.px(hi) + 4.0, axes.area[1] + 14.0],
            10.0,
            Anchor::Start,
            &format!("paper's range {lo:.1}–{hi:.1} s"),
            svg::REFERENCE_COLOUR,
            "",
        );
    }
    doc.finish()
}
