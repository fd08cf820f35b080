//! The one error type of the crate, split by what the caller can do about it.

use std::path::PathBuf;

/// Everything that can go wrong in loading, baking and writing.
///
/// Each variant names the file (or the parameter) at fault, so that the
/// command line can print the message as it is.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read from disk.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file that failed.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A mesh file is malformed or holds data the bake cannot use; the
    /// message names the line, face or vertex at fault.
    #[error("{}: {message}", path.display())]
    InvalidInput {
        /// The file at fault.
        path: PathBuf,
        /// What is wrong, and where in the file.
        message: String,
    },
    /// A file in a format, or with a feature, that is not supported.
    #[error("{}: {message}", path.display())]
    Unsupported {
        /// The file at fault.
        path: PathBuf,
        /// Which format or feature.
        message: String,
    },
    /// A bake parameter is out of its range (map size, `D`, thread count).
    #[error("invalid parameter: {0}")]
    InvalidParams(String),
    /// No GPU adapter could be had, or it lacks what the mode needs.
    #[error("GPU: {0}")]
    Gpu(String),
    /// No low triangle owns a texel of the map: there is nothing to bake
    /// (a wrong UV channel, a layout on another UV tile, degenerate
    /// triangles). `BakeParams::allow_empty` bakes the empty map anyway
    /// (`bake --allow-empty`, which the command line names after it).
    #[error("{}: nothing to bake: none of the {triangles} low triangles owns a texel of the {width}x{height} map ({reasons})", path.display())]
    EmptyBake {
        /// The low mesh.
        path: PathBuf,
        /// Its triangles.
        triangles: usize,
        /// Map width.
        width: u32,
        /// Map height.
        height: u32,
        /// Why they own nothing, counted by reason.
        reasons: String,
        /// How many of them lie wholly outside the map's UV square (on
        /// other UV tiles).
        outside_map: usize,
    },
    /// An output file could not be written; nothing half-written is left.
    #[error("cannot write {}: {message}", path.display())]
    Output {
        /// The file that could not be written.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::InvalidInput {
            path: path.into(),
            message: message.into(),
        }
    }
}
