//! Line plots as PNG (plotters, bitmap backend, the DejaVu Sans font shipped in
//! `assets/fonts/` so that no system font library is needed).

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

static FONT: Once = Once::new();

fn register() {
    FONT.call_once(|| {
        // The font is compiled in; registration fails only on an invalid font file.
        let _ = register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../../assets/fonts/DejaVuSans.ttf"),
        );
    });
}

/// One curve: a legend label, points, and a colour index into a fixed palette.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// (x, y) points.
    pub points: &'a [(f64, f64)],
    /// Dashed horizontal reference instead of a curve through the points.
    pub dashed: bool,
}

/// A plot ([`line_plot`]) that failed to draw or write.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write the plot")]
pub struct PlotError {
    /// The output file.
    pub path: String,
    /// Why.
    #[source]
    pub source: PlotFailure,
}

/// Why a [`PlotError`]'s plot failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotFailure {
    /// No series has a finite point.
    #[error("no finite points to plot")]
    NoPoints,
    /// The output path is taken by something else than a regular file.
    #[error(transparent)]
    Path(#[from] crate::output::PathError),
    /// Drawing or encoding failed.
    #[error(transparent)]
    Draw(#[from] DrawError),
    /// Writing the file failed.
    #[error(transparent)]
    Write(#[from] std::io::Error),
}

/// The error type of the bitmap backend the figures are drawn on.
pub type BackendError = <BitMapBackend<'static> as plotters::backend::DrawingBackend>::ErrorType;

/// Why a figure could not be drawn in memory ([`render_png`], [`panels_png`], ...); the
/// underlying error is the source.
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    /// A canvas without pixels.
    #[error("empty canvas {width}×{height}")]
    EmptyCanvas {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The bitmap backend refused the canvas.
    #[error("the canvas cannot be drawn on")]
    Canvas(#[source] BackendError),
    /// plotters failed to draw.
    #[error("the figure cannot be drawn")]
    Draw(#[from] DrawingAreaErrorKind<BackendError>),
    /// PNG encoding failed.
    #[error("the figure cannot be encoded as PNG")]
    Encode(#[from] image::ImageError),
}

const PALETTE: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// Draws `series` into a 900×560 PNG at `path`.
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
) -> Result<(), PlotError> {
    register();
    let err = |e: PlotFailure| PlotError {
        path: path.display().to_string(),
        source: e,
    };
    let draw = |e: DrawingAreaErrorKind<BackendError>| err(DrawError::from(e).into());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        for &(x, y) in s.points {
            if x.is_finite() && y.is_finite() {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
        }
    }
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        return Err(err(PlotFailure::NoPoints));
    }
    crate::output::check_file(path).map_err(|e| err(e.into()))?;
    let pad = 0.05 * (y1 - y0).max(1e-9);
    // Drawn in memory and encoded here (plotters' own file encoder would bring a second
    // version of `image`), then written to a temporary name and renamed.
    let (w, h) = (900u32, 560u32);
    let mut canvas = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut canvas, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(draw)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
            .map_err(draw)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(draw)?;
        for (k, s) in series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let style = ShapeStyle::from(colour).stroke_width(2);
            let pts = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite());
            let drawn = if s.dashed {
                chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))
            } else {
                chart.draw_series(LineSeries::new(pts, style))
            };
            drawn.map_err(draw)?.label(s.label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(draw)?;
        root.present().map_err(draw)?;
    }
    let png = encode_rgb_png(&canvas, w, h).map_err(|e| err(DrawError::Encode(e).into()))?;
    crate::output::write_atomic(path, &png).map_err(|e| err(e.into()))
}

/// How a [`Curve`] is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    /// A solid polyline.
    Solid,
    /// A dashed polyline.
    Dashed,
    /// A filled circle at each point.
    Markers,
}

/// One curve of a [`Panel`]. A non-finite point breaks the polyline (a gap).
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend label; `None` keeps the curve out of the legend.
    pub label: Option<String>,
    /// (x, y) points, in the panel's coordinates.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub colour: RGBColor,
    /// How it is drawn.
    pub stroke: Stroke,
    /// Line width (or marker radius), pixels.
    pub width: u32,
}

impl Curve {
    /// A curve with the given label, points, colour and stroke, 2 px wide.
    pub fn new(label: &str, points: Vec<(f64, f64)>, colour: RGBColor, stroke: Stroke) -> Self {
        Self {
            label: (!label.is_empty()).then(|| label.to_owned()),
            points,
            colour,
            stroke,
            width: 2,
        }
    }
}

/// One chart of a [`panels_png`] figure.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Caption over the chart.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// The curves, drawn in order.
    pub curves: Vec<Curve>,
    /// Vertical marker lines (x, label), e.g. phase changes.
    pub vlines: Vec<(f64, String)>,
    /// Draw the y axis growing downwards (the numbers are kept as they are).
    pub invert_y: bool,
    /// Widen one of the ranges so that one unit is as long on both axes.
    pub equal_aspect: bool,
}

/// The colour of curve `k` in the fixed palette.
pub fn palette(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Encodes a packed RGB8 buffer of `w`×`h` pixels as a PNG.
pub fn encode_rgb_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut out = Vec::with_capacity(rgb.len() / 8);
    PngEncoder::new_with_quality(&mut out, CompressionType::Default, FilterType::Adaptive)
        .write_image(rgb, w, h, image::ExtendedColorType::Rgb8)?;
    Ok(out)
}

/// Draws `draw` on a white `size` RGB canvas in memory (the bundled font registered) and
/// returns the canvas as PNG bytes; nothing touches the disk.
pub fn render_png<F>(size: (u32, u32), draw: F) -> Result<Vec<u8>, DrawError>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), DrawError>,
{
    let (w, h) = size;
    if w == 0 || h == 0 {
        return Err(DrawError::EmptyCanvas {
            width: w,
            height: h,
        });
    }
    render_png_on(
        image::RgbImage::from_pixel(w, h, image::Rgb([255; 3])),
        draw,
    )
}

/// Draws `draw` over `canvas` (pixel coordinates of the canvas; the bundled font
/// registered) and returns the result as PNG bytes.
pub fn render_png_on<F>(mut canvas: image::RgbImage, draw: F) -> Result<Vec<u8>, DrawError>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), DrawError>,
{
    register();
    let (w, h) = canvas.dimensions();
    if w == 0 || h == 0 {
        return Err(DrawError::EmptyCanvas {
            width: w,
            height: h,
        });
    }
    {
        let backend = BitMapBackend::with_buffer_and_format(&mut canvas, (w, h))
            .map_err(DrawError::Canvas)?;
        let root = backend.into_drawing_area();
        draw(&root)?;
        root.present()?;
    }
    encode_rgb_png(canvas.as_raw(), w, h).map_err(DrawError::Encode)
}

/// A figure of `grid` = (rows, columns) [`Panel`]s under an overall `title`, as PNG bytes
/// of `size` pixels. Panels beyond the grid are ignored; a panel without finite points is
/// drawn empty with a "no data" note.
pub fn panels_png(
    title: &str,
    size: (u32, u32),
    grid: (usize, usize),
    panels: &[Panel],
) -> Result<Vec<u8>, DrawError> {
    render_png(size, |root| {
        let body = if title.is_empty() {
            root.clone()
        } else {
            root.titled(title, ("sans-serif", 24))?
        };
        let areas = body.split_evenly((grid.0.max(1), grid.1.max(1)));
        for (area, panel) in areas.iter().zip(panels) {
            draw_panel(area, panel)?;
        }
        Ok(())
    })
}

/// Finite bounds (x0, x1, y0, y1) of the panel's curves, if any.
fn bounds(p: &Panel) -> Option<(f64, f64, f64, f64)> {
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in p.curves.iter().flat_map(|c| c.points.iter()) {
        if x.is_finite() && y.is_finite() {
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
    }
    b.0.is_finite().then_some(b)
}

/// Widens a degenerate range and pads it by 5 % each side.
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= 1e-9 * lo.abs().max(1.0) {
        let d = 0.5 * lo.abs().max(1.0) * 0.1;
        (lo - d, hi + d)
    } else {
        (lo - 0.05 * span, hi + 0.05 * span)
    }
}

/// Splits points into runs of finite points.
fn runs(points: &[(f64, f64)], flip: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, flip * y));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

const X_LABEL_AREA: u32 = 40;
const Y_LABEL_AREA: u32 = 70;
const MARGIN: u32 = 10;
const CAPTION: u32 = 30;

fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    p: &Panel,
) -> Result<(), DrawError> {
    let (x0, x1, y0, y1, empty) = match bounds(p) {
        Some((x0, x1, y0, y1)) => {
            let (x0, x1) = padded(x0, x1);
            let (y0, y1) = padded(y0, y1);
            (x0, x1, y0, y1, false)
        }
        None => (0.0, 1.0, 0.0, 1.0, true),
    };
    let (x0, x1, y0, y1) = if p.equal_aspect && !empty {
        let (w, h) = area.dim_in_pixel();
        let pw = f64::from(w.saturating_sub(Y_LABEL_AREA + 2 * MARGIN).max(1));
        let ph = f64::from(h.saturating_sub(X_LABEL_AREA + CAPTION + 2 * MARGIN).max(1));
        let (sx, sy) = ((x1 - x0) / pw, (y1 - y0) / ph);
        if sx > sy {
            let c = 0.5 * (y0 + y1);
            let half = 0.5 * sx * ph;
            (x0, x1, c - half, c + half)
        } else {
            let c = 0.5 * (x0 + x1);
            let half = 0.5 * sy * pw;
            (c - half, c + half, y0, y1)
        }
    } else {
        (x0, x1, y0, y1)
    };
    // An inverted axis is drawn by negating the values and the tick labels.
    let flip = if p.invert_y { -1.0 } else { 1.0 };
    let (ya, yb) = if p.invert_y { (-y1, -y0) } else { (y0, y1) };
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(x0..x1, ya..yb)?;
    let fmt_y = move |v: &f64| {
        let v = flip * *v;
        let v = if v == 0.0 { 0.0 } else { v };
        let a = (yb - ya).abs();
        if a >= 20.0 {
            format!("{v:.0}")
        } else if a >= 2.0 {
            format!("{v:.1}")
        } else {
            format!("{v:.2}")
        }
    };
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .y_label_formatter(&fmt_y)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    if empty {
        chart.draw_series(std::iter::once(Text::new(
            "no data",
            (0.45, 0.5),
            ("sans-serif", 16).into_font(),
        )))?;
    }
    let grey = RGBColor(120, 120, 120);
    for (x, label) in &p.vlines {
        if !(x.is_finite() && *x >= x0 && *x <= x1) {
            continue;
        }
        let line = [(*x, ya), (*x, yb)];
        chart.draw_series(DashedLineSeries::new(line, 4, 4, grey.stroke_width(1)))?;
        let top = yb - 0.03 * (yb - ya);
        chart.draw_series(std::iter::once(Text::new(
            label.clone(),
            (*x + 0.005 * (x1 - x0), top),
            ("sans-serif", 14).into_font().color(&grey),
        )))?;
    }
    let mut labelled = false;
    for c in &p.curves {
        let colour = c.colour;
        let width = c.width.max(1);
        let style = ShapeStyle::from(colour).stroke_width(width);
        let mut first = true;
        for run in runs(&c.points, flip) {
            let drawn = match c.stroke {
                Stroke::Solid => chart.draw_series(LineSeries::new(run, style)),
                Stroke::Dashed => chart.draw_series(DashedLineSeries::new(run, 7, 5, style)),
                Stroke::Markers => chart.draw_series(
                    run.into_iter()
                        .map(|pt| Circle::new(pt, width + 1, colour.filled())),
                ),
            }?;
            if first {
                if let Some(label) = &c.label {
                    labelled = true;
                    let stroke = c.stroke;
                    drawn.label(label.as_str()).legend(move |(x, y)| {
                        let el: DynElement<'static, BitMapBackend<'_>, (i32, i32)> = match stroke {
                            Stroke::Markers => {
                                Circle::new((x + 9, y), width + 1, colour.filled()).into_dyn()
                            }
                            _ => PathElement::new(vec![(x, y), (x + 18, y)], style).into_dyn(),
                        };
                        el
                    });
                }
                first = false;
            }
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let pts: Vec<(f64, f64)> = (0..100)
            .map(|i| (i as f64 * 0.01, (i as f64 * 0.1).sin()))
            .collect();
        let flat = [(0.0, 0.5), (0.99, 0.5)];
        line_plot(
            &path,
            "test",
            "t (s)",
            "y",
            &[
                Series {
                    label: "sin",
                    points: &pts,
                    dashed: false,
                },
                Series {
                    label: "ref",
                    points: &flat,
                    dashed: true,
                },
            ],
        )
        .unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), (900, 560));
        assert!(line_plot(&path, "empty", "x", "y", &[]).is_err());
    }

    #[test]
    fn panels_render_with_gaps_inverted_axes_and_empty_panels() {
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|i| {
                let t = i as f64 * 0.1;
                (t, if i % 10 == 3 { f64::NAN } else { t.sin() })
            })
            .collect();
        let full = Panel {
            title: "a".into(),
            x_label: "t (s)".into(),
            y_label: "y".into(),
            curves: vec![
                Curve::new("sin", pts.clone(), palette(0), Stroke::Solid),
                Curve::new("dots", pts.clone(), palette(1), Stroke::Markers),
                Curve::new("", pts, palette(2), Stroke::Dashed),
            ],
            vlines: vec![(1.0, "1".into()), (99.0, "off".into())],
            invert_y: true,
            equal_aspect: true,
        };
        let png = panels_png("t", (800, 600), (2, 1), &[full, Panel::default()]).unwrap();
        let img = image::load_from_memory(&png).unwrap();
        assert_eq!((img.width(), img.height()), (800, 600));
        assert!(render_png((0, 10), |_| Ok(())).is_err());
    }
}
