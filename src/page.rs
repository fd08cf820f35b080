//! The self-contained report page of a verdict (`report.html`): the two
//! maps side by side, the difference picture with its legend, a histogram
//! of `|d| / D`, the worst texels, the islands, and the verdict; pictures
//! embedded, so the page is one file.

use base64::Engine;

use crate::output::encode_png_rgb;
use crate::verify::Verdict;

/// A grey picture of displacements in `[-D, D]` (NaN black).
fn grey(values: &[f32], d: f64) -> Vec<u8> {
    values
        .iter()
        .flat_map(|&v| {
            let g = if v.is_nan() {
                0
            } else {
                (((v as f64 + d) / (2.0 * d)).clamp(0.0, 1.0) * 255.0).round() as u8
            };
            [g, g, g]
        })
        .collect()
}

fn img(width: u32, height: u32, rgb: &[u8], alt: &str) -> String {
    let png = encode_png_rgb(width, height, rgb).unwrap_or_default();
    let data = base64::engine::general_purpose::STANDARD.encode(png);
    format!("<figure><img alt=\"{alt}\" src=\"data:image/png;base64,{data}\"><figcaption>{alt}</figcaption></figure>")
}

/// An inline SVG histogram of `|d| / D` on a log scale of decades.
fn histogram(diffs: &[f64]) -> String {
    let edges: Vec<f64> = (-9..=0).map(|e| 10f64.powi(e)).collect();
    let mut bins = vec![0u64; edges.len() + 1];
    for &x in diffs {
        let k = edges.iter().position(|&e| x < e).unwrap_or(edges.len());
        bins[k] += 1;
    }
    let top = bins.iter().copied().max().unwrap_or(1).max(1) as f64;
    let mut svg = String::from("<svg width=\"640\" height=\"220\" xmlns=\"http://www.w3.org/2000/svg\" font-family=\"sans-serif\" font-size=\"11\">");
    for (k, &n) in bins.iter().enumerate() {
        let hgt = if n == 0 {
            0.0
        } else {
            160.0 * ((n as f64).ln_1p() / top.ln_1p())
        };
        let x = 10 + k * 56;
        svg.push_str(&format!(
            "<rect x=\"{x}\" y=\"{:.1}\" width=\"48\" height=\"{hgt:.1}\" fill=\"#5577aa\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"middle\">{n}</text>",
            180.0 - hgt,
            x + 24,
            175.0 - hgt
        ));
        let label = match k {
            0 => "< 1e-9".to_string(),
            k if k == edges.len() => ">= 1".to_string(),
            k => format!("< 1e{}", k as i32 - 9),
        };
        svg.push_str(&format!(
            "<text x=\"{}\" y=\"200\" text-anchor=\"middle\">{label}</text>",
            x + 24
        ));
    }
    svg.push_str("<text x=\"10\" y=\"215\">|d| / D of the compared texels (bar height: log of the count)</text></svg>");
    svg
}

/// The page for a verdict (`report.html`).
#[must_use]
pub fn verify_page(v: &Verdict, title: &str) -> String {
    let (width, height) = (v.width, v.height);
    let reference = &v.reference;
    let d = v.max_dist;
    let status = if v.within_bounds {
        let caveat = v.caveat.as_ref().map_or(String::new(), |c| {
            format!("<p class=\"bad\">But {}</p>", esc(c))
        });
        format!("<p class=\"ok\">Within bounds</p>{caveat}")
    } else {
        format!(
            "<p class=\"bad\">Out of bounds</p><ul>{}</ul>",
            v.failures
                .iter()
                .map(|f| format!("<li>{}</li>", esc(f)))
                .collect::<String>()
        )
    };
    let diffs: Vec<f64> = reference
        .iter()
        .zip(&v.read)
        .filter(|(r, m)| !r.is_nan() && !m.is_nan())
        .map(|(&r, &m)| (r as f64 - m as f64).abs() / d)
        .collect();
    let worst: String = v
        .worst
        .iter()
        .map(|w| format!("<tr><td>{}</td><td>{}</td><td>{:.6e}</td><td>{:.6e}</td><td>{:.3e}</td><td>{}</td><td>{}</td></tr>", w.x, w.y, w.reference, w.map, w.diff, w.low_triangle, w.high_triangle))
        .collect();
    let islands: String = v
        .islands
        .iter()
        .take(10)
        .map(|i| format!("<tr><td>{}</td><td>{:?}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>", i.index, i.first, i.low_triangle, i.texels, i.compared, i.agree, i.inside_missing, if i.within_bounds { "yes" } else { "<b>no</b>" }))
        .collect();
    format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{title}</title><style>body{{font-family:sans-serif;margin:2em;max-width:1100px}}figure{{display:inline-block;margin:0 1em 1em 0}}img{{width:320px;image-rendering:pixelated;border:1px solid #ccc}}.ok{{color:#070;font-size:1.4em}}.bad{{color:#a00;font-size:1.4em}}td,th{{padding:2px 8px;text-align:right}}table{{border-collapse:collapse}}tr:nth-child(even){{background:#f4f4f4}}</style></head><body>\
<h1>{title}</h1>{status}\
<p>Profile <b>{:?}</b>: {:.4}% of {} compared texels within {} D (at least {:.1}% asked, and {:.1}% on every island of {} texels or more); p99.9 of |d|/D {:.3e}, largest {:.3e}. D = {}. Read as {}.</p>\
<p>Coverage: both {}, only the reference {}, only the map {}, reference misses not judged {}, unowned (not judged) {}; inside the islands, the map lacks {} of the {} texels the reference hits.</p>\
{}{}{}\
<p>Difference picture: grey within the tolerance, magenta beyond, blue the reference only, cyan the map only, dark grey a miss not judged, black unowned.</p>\
{}<h2>Worst texels</h2><table><tr><th>x</th><th>y</th><th>reference</th><th>map</th><th>|d|/D</th><th>low</th><th>high</th></tr>{worst}</table>\
<h2>Islands with the most disagreement</h2><table><tr><th>island</th><th>first texel</th><th>low</th><th>texels</th><th>compared</th><th>within</th><th>lacking inside</th><th>within bounds</th></tr>{islands}</table></body></html>\n",
        v.profile,
        100.0 * v.agree,
        v.compared,
        v.tolerance,
        100.0 * v.min_agree,
        100.0 * v.min_island_agree,
        crate::verify::ISLAND_TEXELS,
        v.p999,
        v.max,
        d,
        esc(&v.reading.describe()),
        v.coverage.both,
        v.coverage.only_reference,
        v.coverage.only_map,
        v.coverage.reference_misses_unjudged,
        v.coverage.unowned,
        v.coverage.inside_missing,
        v.coverage.inside,
        img(width, height, &grey(reference, d), "the reference (CPU)"),
        img(width, height, &grey(&v.read, d), "the map, as read"),
        img(width, height, &v.picture, "where they differ"),
        histogram(&diffs),
    )
}

/// Text for HTML.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The page of a comparison (`dispbake compare`'s `report.html`): each
/// backend's map side by side, then per pair its verdict and figures and
/// its difference picture with the legend; pictures embedded.
#[must_use]
pub fn compare_page(report: &crate::CompareReport, maps: &[(&str, &crate::TexelMap)]) -> String {
    let (w, h, d) = (report.width, report.height, report.max_dist);
    let figures: String = maps
        .iter()
        .map(|(name, m)| {
            let values: Vec<f32> = (0..m.winner.len())
                .map(|t| m.displacement(t).map_or(f32::NAN, |x| x as f32))
                .collect();
            img(w, h, &grey(&values, d), name)
        })
        .collect();
    let pairs: String = report
        .pairs
        .iter()
        .map(|p| {
            let c = &p.comparison;
            let verdict = if c.within_bounds {
                "<span class=\"ok\">within bounds</span>".to_string()
            } else {
                format!(
                    "<span class=\"bad\">out of bounds</span>: {}",
                    esc(&c.failures.join("; "))
                )
            };
            format!(
                "<h2>{} against {}</h2><p>{verdict}</p><p>{}</p>{}",
                esc(&p.a),
                esc(&p.b),
                esc(&c.summary(&p.a, &p.b, d)),
                img(
                    w,
                    h,
                    &c.picture,
                    &format!("where {} and {} differ", p.a, p.b)
                )
            )
        })
        .collect();
    format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>compare</title><style>body{{font-family:sans-serif;margin:2em;max-width:1100px}}figure{{display:inline-block;margin:0 1em 1em 0}}img{{width:320px;image-rendering:pixelated;border:1px solid #ccc}}.ok{{color:#070}}.bad{{color:#a00}}</style></head><body>\
<h1>{} on {} ({w}x{h}, D = {d})</h1><p>{}</p>{figures}{pairs}<p>Legend: {}.</p></body></html>\n",
        esc(&report.high),
        esc(&report.low),
        if report.within_bounds { "Every pair within the bounds of SPEC 9." } else { "A pair is out of bounds." },
        esc(&report.legend),
    )
}
