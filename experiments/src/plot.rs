//! The experiments' pictures, as SVG through `plotters`.

use plotters::prelude::*;

use crate::Confusion;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Markers only.
    Points,
    /// Markers joined by a line.
    Line,
}

/// One named set of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    /// In the legend.
    pub name: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// How to draw them.
    pub style: Style,
}

impl Series {
    /// Markers only.
    pub fn points(name: &str, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            style: Style::Points,
        }
    }

    /// Markers joined by a line.
    pub fn line(name: &str, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            style: Style::Line,
        }
    }
}

/// A scatter or line chart.
#[derive(Debug, Clone)]
pub struct Plot<'a> {
    /// Above the chart.
    pub title: &'a str,
    /// Under the x axis.
    pub x_label: &'a str,
    /// Beside the y axis.
    pub y_label: &'a str,
    /// Names for x = 0, 1, 2, ... instead of numbers (one point per category).
    pub categories: Option<Vec<String>>,
    /// What is drawn.
    pub series: Vec<Series>,
}

const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

/// The range of `values` with a margin, never empty.
fn span(values: impl Iterator<Item = f64>, floor_at_zero: bool) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let lo = if floor_at_zero { lo.min(0.0) } else { lo };
    // One value only: a span around it, not a hair's width.
    let pad = if hi - lo > 1e-9 {
        (hi - lo) * 0.08
    } else {
        (hi.abs() * 0.1).max(1.0)
    };
    (lo - pad, hi + pad)
}

impl Plot<'_> {
    /// The chart as an SVG document.
    pub fn svg(&self) -> String {
        let mut out = String::new();
        let categorical = self.categories.is_some();
        {
            let height = if categorical { 560 } else { 480 };
            let root = SVGBackend::with_string(&mut out, (860, height)).into_drawing_area();
            // Drawing into a String cannot fail; a failure would only lose the picture.
            let _ = self.draw(&root, categorical);
            let _ = root.present();
        }
        out
    }

    fn draw(
        &self,
        root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
        categorical: bool,
    ) -> Result<(), Box<dyn std::error::Error + '_>> {
        root.fill(&WHITE)?;
        let all = || self.series.iter().flat_map(|s| s.points.iter());
        let (x0, x1) = match &self.categories {
            Some(c) => (-0.5, c.len() as f64 - 0.5),
            None => span(all().map(|p| p.0), false),
        };
        let (y0, mut y1) = span(all().map(|p| p.1), true);
        if !categorical {
            // Headroom for the legend in the upper right, a line per series, so it covers no data.
            y1 += (y1 - y0) * 0.07 * self.series.len() as f64;
        }
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(if categorical { 140 } else { 44 })
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let names = self.categories.clone().unwrap_or_default();
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(self.x_label).y_desc(self.y_label);
        let label = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        if categorical {
            mesh.x_labels(names.len() * 2 + 1)
                .x_label_formatter(&label)
                .x_label_style(
                    ("sans-serif", 12)
                        .into_font()
                        .transform(FontTransform::Rotate90),
                )
                .disable_x_mesh();
        }
        mesh.draw()?;
        for (k, s) in self.series.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            // Side by side within a category, so equal values stay visible.
            let dx = if categorical {
                (k as f64 - (self.series.len() as f64 - 1.0) / 2.0) * 0.12
            } else {
                0.0
            };
            let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0 + dx, p.1)).collect();
            // A line that later lines cover exactly is drawn wider by 3 px per covering line, so
            // methods that agree all show.
            let size = if s.style == Style::Line { 3 } else { 5 };
            if s.style == Style::Line {
                let covering = self.series[k + 1..]
                    .iter()
                    .filter(|t| t.style == Style::Line && t.points == s.points)
                    .count();
                let width = 3 + 3 * covering as u32;
                chart.draw_series(LineSeries::new(pts.clone(), colour.stroke_width(width)))?;
            }
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, size, colour.filled())))?
                .label(s.name.as_str())
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(if categorical {
                SeriesLabelPosition::UpperLeft
            } else {
                SeriesLabelPosition::UpperRight
            })
            .draw()?;
        Ok(())
    }
}

/// Per method, its cases as a stacked bar: true positives, false positives, true negatives,
/// false negatives.
pub fn confusion_svg(counts: &[(&'static str, Confusion)]) -> String {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (860, 120 + 60 * counts.len() as u32))
            .into_drawing_area();
        let _ = draw_confusion(&root, counts);
        let _ = root.present();
    }
    out
}

fn draw_confusion(
    root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    counts: &[(&'static str, Confusion)],
) -> Result<(), Box<dyn std::error::Error + 'static>> {
    root.fill(&WHITE)?;
    let total = counts
        .iter()
        .map(|(_, c)| c.true_stable + c.false_stable + c.true_falls + c.false_falls)
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let names: Vec<&str> = counts.iter().map(|(m, _)| *m).collect();
    let mut chart = ChartBuilder::on(root)
        .caption(
            "Each method against physics (every simulated case)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(170)
        // Room on the right for the legend.
        .build_cartesian_2d(0.0..total * 1.5, -0.5..counts.len() as f64 - 0.5)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("cases")
        .y_labels(counts.len() * 2 + 1)
        .y_label_formatter(&|y: &f64| {
            let i = y.round();
            if (y - i).abs() < 1e-6 && i >= 0.0 {
                names
                    .get(i as usize)
                    .map(|s| s.to_string())
                    .unwrap_or_default()
            } else {
                String::new()
            }
        })
        .disable_y_mesh()
        .draw()
        .map_err(|e| e.to_string())?;
    let parts: [(&str, RGBColor); 4] = [
        ("true positive (stable, stood)", RGBColor(44, 160, 44)),
        ("false positive (stable, fell)", RGBColor(214, 39, 40)),
        ("true negative (falls, fell)", RGBColor(31, 119, 180)),
        ("false negative (falls, stood)", RGBColor(255, 127, 14)),
    ];
    for (p, (name, colour)) in parts.iter().enumerate() {
        let bars: Vec<Rectangle<(f64, f64)>> = counts
            .iter()
            .enumerate()
            .map(|(i, (_, c))| {
                let v = [c.true_stable, c.false_stable, c.true_falls, c.false_falls];
                let start: usize = v[..p].iter().sum();
                let y = i as f64;
                Rectangle::new(
                    [(start as f64, y - 0.3), ((start + v[p]) as f64, y + 0.3)],
                    colour.filled(),
                )
            })
            .collect();
        let colour = *colour;
        chart
            .draw_series(bars)
            .map_err(|e| e.to_string())?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::MiddleRight)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// One cell of a success map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapCell {
    /// Its column's value.
    pub x: f64,
    /// Its row's value.
    pub y: f64,
    /// Succeeded (green) or not (red).
    pub ok: bool,
    /// Written in the cell.
    pub label: String,
}

/// One success map: a grid of the distinct x and y values of its cells.
#[derive(Debug, Clone, Default)]
pub struct MapPanel<'a> {
    /// Under the x axis.
    pub x_label: &'a str,
    /// Beside the y axis.
    pub y_label: &'a str,
    /// Names for the x values in order (empty: the numbers).
    pub x_names: Vec<String>,
    /// Names for the y values in order (empty: the numbers).
    pub y_names: Vec<String>,
    /// The cells.
    pub cells: Vec<MapCell>,
}

/// Success maps side by side.
pub fn map_svg(title: &str, panels: &[MapPanel<'_>]) -> String {
    let mut out = String::new();
    {
        let named = panels.iter().any(|p| !p.y_names.is_empty());
        let width = (520 * panels.len().max(1) as u32).max(if named { 960 } else { 860 });
        let root = SVGBackend::with_string(&mut out, (width, 540)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let root = root.titled(title, ("sans-serif", 18)).unwrap_or(root);
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, panel) in areas.iter().zip(panels) {
            let _ = draw_map(area, panel);
        }
        let _ = root.present();
    }
    out
}

/// The distinct values, in order.
fn levels(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    v
}

fn draw_map(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    panel: &MapPanel<'_>,
) -> Result<(), Box<dyn std::error::Error + 'static>> {
    let cells = &panel.cells;
    let xs = levels(cells.iter().map(|c| c.x));
    let ys = levels(cells.iter().map(|c| c.y));
    let index = |v: &[f64], x: f64| v.iter().position(|l| (l - x).abs() < 1e-9).unwrap_or(0) as f64;
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(if panel.y_names.is_empty() { 64 } else { 300 })
        .build_cartesian_2d(-0.5..xs.len() as f64 - 0.5, -0.5..ys.len() as f64 - 0.5)
        .map_err(|e| e.to_string())?;
    let name = |v: &[f64], names: &[String], x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 {
            let i = i as usize;
            names
                .get(i)
                .cloned()
                .or_else(|| v.get(i).map(|l| format!("{l}")))
                .unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .x_desc(panel.x_label)
        .y_desc(if panel.y_names.is_empty() {
            panel.y_label
        } else {
            ""
        })
        .x_labels(xs.len() * 2 + 1)
        .y_labels(ys.len() * 2 + 1)
        .x_label_formatter(&|x| name(&xs, &panel.x_names, x))
        .y_label_formatter(&|y| name(&ys, &panel.y_names, y))
        .disable_mesh()
        .draw()
        .map_err(|e| e.to_string())?;
    let green = RGBColor(120, 200, 120);
    let red = RGBColor(230, 110, 100);
    chart
        .draw_series(cells.iter().map(|c| {
            let (x, y) = (index(&xs, c.x), index(&ys, c.y));
            Rectangle::new(
                [(x - 0.47, y - 0.47), (x + 0.47, y + 0.47)],
                if c.ok { green } else { red }.filled(),
            )
        }))
        .map_err(|e| e.to_string())?;
    let size = if xs.len() > 6 { 11 } else { 14 };
    chart
        .draw_series(cells.iter().map(|c| {
            let (x, y) = (index(&xs, c.x), index(&ys, c.y));
            Text::new(
                c.label.clone(),
                (x - 0.35, y + 0.1),
                ("sans-serif", size).into_font(),
            )
        }))
        .map_err(|e| e.to_string())?;
    Ok(())
}
