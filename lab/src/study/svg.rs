//! Hand-written SVG for the studies: a tiny document builder, axes with "nice" ticks,
//! histograms, line plots with error bars, scatter plots and colour scales. No dependencies:
//! every element is a line of text, every text is escaped, every number is finite (a value that
//! is not is drawn nowhere).

// Drawing only: nothing here feeds a game, so std math is fine (see clippy.toml).
#![allow(clippy::disallowed_methods)]

use std::fmt::Write as _;

/// Series colours, in order: blue, orange, green, purple, brown.
pub const PALETTE: [&str; 5] = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b"];
/// Colour of reference marks (the paper's values).
pub const REFERENCE_COLOUR: &str = "#d62728";
/// Colour of the gate.
pub const GATE_COLOUR: &str = "#f0a000";

/// An SVG document being written.
#[derive(Debug, Clone)]
pub struct Svg {
    width: f64,
    height: f64,
    body: String,
}

/// Escape text for XML content and attribute values (the trajectory plot's, shared).
pub use crate::plot::escape;

/// A number for an attribute: one decimal, and 0 for anything not finite.
fn n(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "0".to_string()
    }
}

/// How text is anchored horizontally.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// Left edge at x.
    Start,
    /// Centred on x.
    Middle,
    /// Right edge at x.
    End,
}

impl Anchor {
    fn as_str(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        }
    }
}

impl Svg {
    /// A blank white page of `width` × `height` pixels.
    pub fn new(width: f64, height: f64) -> Svg {
        let mut svg = Svg {
            width,
            height,
            body: String::new(),
        };
        svg.raw(&format!(
            "<rect x=\"0\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"#ffffff\"/>",
            n(width),
            n(height)
        ));
        svg
    }

    /// Append one element as written (the caller escapes).
    fn raw(&mut self, element: &str) {
        self.body.push_str(element);
        self.body.push('\n');
    }

    /// A line segment.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], colour: &str, width: f64, extra: &str) {
        if !(a.iter().chain(&b).all(|v| v.is_finite())) {
            return;
        }
        self.raw(&format!(
            "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{}\" stroke-width=\"{}\"{}/>",
            n(a[0]),
            n(a[1]),
            n(b[0]),
            n(b[1]),
            escape(colour),
            n(width),
            extra
        ));
    }

    /// A rectangle `[x, y, w, h]` (pixels) filled with `fill`, optional stroke.
    pub fn rect(&mut self, r: [f64; 4], fill: &str, stroke: Option<&str>, extra: &str) {
        if !(r.iter().all(|v| v.is_finite())) || r[2] < 0.0 || r[3] < 0.0 {
            return;
        }
        let stroke = stroke.map_or(String::new(), |s| {
            format!(" stroke=\"{}\" stroke-width=\"1\"", escape(s))
        });
        self.raw(&format!(
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{}\"{}{}/>",
            n(r[0]),
            n(r[1]),
            n(r[2]),
            n(r[3]),
            escape(fill),
            stroke,
            extra
        ));
    }

    /// A circle.
    pub fn circle(&mut self, c: [f64; 2], radius: f64, fill: &str, stroke: Option<&str>) {
        if !(c[0].is_finite() && c[1].is_finite() && radius.is_finite()) {
            return;
        }
        let stroke = stroke.map_or(String::new(), |s| {
            format!(" stroke=\"{}\" stroke-width=\"1.2\"", escape(s))
        });
        self.raw(&format!(
            "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\"{}/>",
            n(c[0]),
            n(c[1]),
            n(radius),
            escape(fill),
            stroke
        ));
    }

    /// A polyline (open) or polygon (closed) through `points`; non-finite points are skipped.
    pub fn path(
        &mut self,
        points: &[[f64; 2]],
        closed: bool,
        stroke: &str,
        width: f64,
        fill: &str,
    ) {
        let pts: Vec<String> = points
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|p| format!("{},{}", n(p[0]), n(p[1])))
            .collect();
        if pts.len() < 2 {
            return;
        }
        let tag = if closed { "polygon" } else { "polyline" };
        self.raw(&format!(
            "<{tag} points=\"{}\" fill=\"{}\" stroke=\"{}\" stroke-width=\"{}\" stroke-linejoin=\"round\"/>",
            pts.join(" "),
            escape(fill),
            escape(stroke),
            n(width)
        ));
    }

    /// A filled polygon with a fill opacity and no stroke.
    pub fn polygon_fill(&mut self, points: &[[f64; 2]], fill: &str, opacity: f64) {
        let pts: Vec<String> = points
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|p| format!("{},{}", n(p[0]), n(p[1])))
            .collect();
        if pts.len() < 3 {
            return;
        }
        self.raw(&format!(
            "<polygon points=\"{}\" fill=\"{}\" fill-opacity=\"{:.2}\" stroke=\"none\"/>",
            pts.join(" "),
            escape(fill),
            opacity.clamp(0.0, 1.0)
        ));
    }

    /// Text at `p` (baseline), `size` pixels.
    pub fn text(&mut self, p: [f64; 2], size: f64, anchor: Anchor, text: &str) {
        self.text_styled(p, size, anchor, text, "#222222", "");
    }

    /// Text with a colour and extra attributes (e.g. a rotation).
    pub fn text_styled(
        &mut self,
        p: [f64; 2],
        size: f64,
        anchor: Anchor,
        text: &str,
        colour: &str,
        extra: &str,
    ) {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return;
        }
        self.raw(&format!(
            "<text x=\"{}\" y=\"{}\" font-size=\"{}\" text-anchor=\"{}\" fill=\"{}\"{}>{}</text>",
            n(p[0]),
            n(p[1]),
            n(size),
            anchor.as_str(),
            escape(colour),
            extra,
            escape(text)
        ));
    }

    /// The finished document.
    pub fn finish(self) -> String {
        let mut out = String::with_capacity(self.body.len() + 300);
        let _ = writeln!(
            out,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"Helvetica, Arial, sans-serif\">",
            w = n(self.width),
            h = n(self.height)
        );
        out.push_str(&self.body);
        out.push_str("</svg>\n");
        out
    }
}

/// "Nice" tick values covering `[lo, hi]`, about `count` of them.
pub fn nice_ticks(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / count.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() * step;
    let mut ticks = Vec::new();
    let mut k = 0.0;
    while first + k * step <= hi + step * 1e-9 && ticks.len() < 100 {
        ticks.push(first + k * step);
        k += 1.0;
    }
    ticks
}

/// A tick label: no more decimals than needed.
pub fn tick_label(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else if (v * 10.0 - (v * 10.0).round()).abs() < 1e-9 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A plotting area: data ranges mapped onto a pixel rectangle (y up).
#[derive(Debug, Clone, Copy)]
pub struct Axes {
    /// Pixel rectangle `[left, top, width, height]`.
    pub area: [f64; 4],
    /// Data x range.
    pub x: [f64; 2],
    /// Data y range.
    pub y: [f64; 2],
}

impl Axes {
    /// Data x to pixels.
    pub fn px(&self, x: f64) -> f64 {
        self.area[0] + (x - self.x[0]) / (self.x[1] - self.x[0]) * self.area[2]
    }

    /// Data y to pixels.
    pub fn py(&self, y: f64) -> f64 {
        self.area[1] + self.area[3] - (y - self.y[0]) / (self.y[1] - self.y[0]) * self.area[3]
    }

    /// Data point to pixels.
    pub fn p(&self, x: f64, y: f64) -> [f64; 2] {
        [self.px(x), self.py(y)]
    }

    /// Frame, grid lines, ticks and axis labels; `x_ticks`/`y_ticks` are data values.
    pub fn draw(
        &self,
        svg: &mut Svg,
        x_ticks: &[f64],
        y_ticks: &[f64],
        x_label: &str,
        y_label: &str,
    ) {
        let [l, t, w, h] = self.area;
        for &v in y_ticks {
            let y = self.py(v);
            svg.line([l, y], [l + w, y], "#e4e4e4", 1.0, "");
            svg.text([l - 6.0, y + 4.0], 11.0, Anchor::End, &tick_label(v));
        }
        for &v in x_ticks {
            let x = self.px(v);
            svg.line([x, t + h], [x, t + h + 5.0], "#222222", 1.0, "");
            svg.text([x, t + h + 18.0], 11.0, Anchor::Middle, &tick_label(v));
        }
        svg.rect([l, t, w, h], "none", Some("#222222"), "");
        svg.text([l + w / 2.0, t + h + 36.0], 12.0, Anchor::Middle, x_label);
        let (cx, cy) = (l - 42.0, t + h / 2.0);
        svg.text_styled(
            [cx, cy],
            12.0,
            Anchor::Middle,
            y_label,
            "#222222",
            &format!(" transform=\"rotate(-90 {} {})\"", n(cx), n(cy)),
        );
    }
}

/// A legend: one coloured swatch and label per entry, in a row from `at`.
pub fn legend(svg: &mut Svg, at: [f64; 2], entries: &[(&str, &str)]) {
    let mut x = at[0];
    for (colour, label) in entries {
        svg.rect([x, at[1] - 9.0, 14.0, 10.0], colour, None, "");
        svg.text([x + 19.0, at[1]], 11.0, Anchor::Start, label);
        x += 30.0 + 6.5 * label.chars().count() as f64;
    }
}

/// One series of a line or scatter plot: points `(x, y, y_low, y_high)`.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub colour: String,
    /// Points with their error bar (`y_low`, `y_high`; equal to `y` for none).
    pub points: Vec<[f64; 4]>,
}

/// A panel of a line plot (or, with `lines == false`, a scatter plot) with error bars.
pub struct Panel<'a> {
    /// The panel's title.
    pub title: &'a str,
    /// y axis label.
    pub y_label: &'a str,
    /// y range (data).
    pub y_range: [f64; 2],
    /// The series.
    pub series: &'a [Series],
}

/// A figure of stacked panels sharing an x axis: `x_values` are marked as ticks when given.
pub fn line_plot(
    title: &str,
    x_label: &str,
    x_range: [f64; 2],
    x_ticks: &[f64],
    panels: &[Panel<'_>],
    lines: bool,
    note: &str,
) -> String {
    let (width, panel_h, left, top) = (720.0, 240.0, 80.0, 56.0);
    let gap = 70.0;
    let height = top + panels.len() as f64 * (panel_h + gap) + 30.0;
    let mut svg = Svg::new(width, height);
    svg.text([width / 2.0, 22.0], 15.0, Anchor::Middle, title);
    let mut entries: Vec<(&str, &str)> = Vec::new();
    if let Some(p) = panels.first() {
        for s in p.series {
            entries.push((s.colour.as_str(), s.label.as_str()));
        }
    }
    legend(&mut svg, [left, 42.0], &entries);
    // Series are offset a little along x so that their error bars do not hide each other.
    let span = x_range[1] - x_range[0];
    for (k, panel) in panels.iter().enumerate() {
        let axes = Axes {
            area: [
                left,
                top + k as f64 * (panel_h + gap) + 12.0,
                width - left - 30.0,
                panel_h,
            ],
            x: x_range,
            y: panel.y_range,
        };
        let y_ticks = nice_ticks(panel.y_range[0], panel.y_range[1], 5);
        axes.draw(&mut svg, x_ticks, &y_ticks, x_label, panel.y_label);
        svg.text(
            [axes.area[0], axes.area[1] - 5.0],
            12.0,
            Anchor::Start,
            panel.title,
        );
        let count = panel.series.len().max(1) as f64;
        for (j, s) in panel.series.iter().enumerate() {
            let dx = (j as f64 - (count - 1.0) / 2.0) * span * 0.012;
            let pts: Vec<[f64; 2]> = s
                .points
                .iter()
                .filter(|p| p.iter().all(|v| v.is_finite()))
                .map(|p| axes.p(p[0] + dx, p[1]))
                .collect();
            if lines {
                svg.path(&pts, false, &s.colour, 2.0, "none");
            }
            for p in s.points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
                let x = axes.px(p[0] + dx);
                if p[2] < p[3] {
                    let (lo, hi) = (axes.py(p[2]), axes.py(p[3]));
                    svg.line([x, lo], [x, hi], &s.colour, 1.4, "");
                    svg.line([x - 4.0, lo], [x + 4.0, lo], &s.colour, 1.4, "");
                    svg.line([x - 4.0, hi], [x + 4.0, hi], &s.colour, 1.4, "");
                }
                svg.circle([x, axes.py(p[1])], 3.5, &s.colour, Some("#ffffff"));
            }
        }
    }
    if !note.is_empty() {
        svg.text([left, height - 10.0], 11.0, Anchor::Start, note);
    }
    svg.finish()
}

/// A value in [0, 1] as a colour from red (0) through yellow (0.5) to green (1).
pub fn red_yellow_green(v: f64) -> String {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (r, g, b) = if v < 0.5 {
        let t = v / 0.5;
        (
            215.0 + t * (254.0 - 215.0),
            48.0 + t * (224.0 - 48.0),
            39.0 + t * (139.0 - 39.0),
        )
    } else {
        let t = (v - 0.5) / 0.5;
        (
            254.0 + t * (26.0 - 254.0),
            224.0 + t * (152.0 - 224.0),
            139.0 + t * (80.0 - 139.0),
        )
    };
    format!("#{:02x}{:02x}{:02x}", r as u8, g as u8, b as u8)
}

/// A value in [0, 1] as a colour from pale yellow (0) to dark blue (1).
pub fn sequential_blue(v: f64) -> String {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let stops = [
        (255.0, 255.0, 204.0),
        (161.0, 218.0, 180.0),
        (65.0, 182.0, 196.0),
        (34.0, 94.0, 168.0),
        (12.0, 44.0, 132.0),
    ];
    let pos = v * (stops.len() - 1) as f64;
    let i = (pos.floor() as usize).min(stops.len() - 2);
    let t = pos - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    let mix = |x: f64, y: f64| (x + t * (y - x)) as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

/// A horizontal colour bar at `[x, y, w, h]` for `scale` over `[lo, hi]`, labelled.
pub fn colour_bar(
    svg: &mut Svg,
    r: [f64; 4],
    scale: fn(f64) -> String,
    range: [f64; 2],
    label: &str,
) {
    let steps = 40;
    for k in 0..steps {
        let v = (k as f64 + 0.5) / steps as f64;
        svg.rect(
            [
                r[0] + r[2] * k as f64 / steps as f64,
                r[1],
                r[2] / steps as f64 + 0.5,
                r[3],
            ],
            &scale(v),
            None,
            "",
        );
    }
    svg.rect(r, "none", Some("#222222"), "");
    for v in nice_ticks(range[0], range[1], 4) {
        let x = r[0] + (v - range[0]) / (range[1] - range[0]) * r[2];
        svg.line([x, r[1] + r[3]], [x, r[1] + r[3] + 4.0], "#222222", 1.0, "");
        svg.text(
            [x, r[1] + r[3] + 15.0],
            10.0,
            Anchor::Middle,
            &tick_label(v),
        );
    }
    svg.text([r[0], r[1] - 4.0], 11.0, Anchor::Start, label);
}
