//! The command line's own parts (the binary only; the library has none of
//! this).

pub(crate) mod args;

use dispbake::{samples, Error, Pair, DEFAULT_MAX_DIST_FRACTION};

use args::PairArgs;

/// A progress bar over the low triangles (quiet where stderr is not a
/// terminal).
pub(crate) fn progress_bar(low_triangles: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(low_triangles);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} low triangles {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// The pair (the Sphere sample without files), its names, `D` and where
/// `D` came from.
pub(crate) fn load_pair(args: &PairArgs) -> Result<(Pair, String, String, f64, String), Error> {
    let (pair, high, low) = match (&args.high, &args.low) {
        (Some(h), Some(l)) => (
            Pair::load(h, l)?,
            h.display().to_string(),
            l.display().to_string(),
        ),
        _ => {
            let (h, l) = samples::sphere_pair();
            let names = (
                h.source.display().to_string(),
                l.source.display().to_string(),
            );
            (Pair::new(&h, &l)?, names.0, names.1)
        }
    };
    let (d, source) = match args.max_dist {
        Some(d) => (d, "given".to_string()),
        None => (
            pair.default_max_dist(),
            format!(
                "default: {}% of the high mesh's bounding-box diagonal",
                DEFAULT_MAX_DIST_FRACTION * 100.0
            ),
        ),
    };
    Ok((pair.on_tile(args.tile)?, high, low, d, source))
}
