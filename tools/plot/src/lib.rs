//! Every figure mrldm draws, as PNG: the mock host's space-time diagram and
//! the benchmark's percentiles ([`host`]), the paper's Figures 4 and 5
//! ([`scenario`]), and the calibration's box plots and histograms
//! (`calibration`, with the `calibration` feature).
//!
//! The edge of the workspace: the one crate that links plotters. It may
//! depend on the results it draws (mock host, scenes, calibration) and on
//! plotters and png; nothing but the command line depends on it. Images are
//! drawn into memory and written with the `png` crate.

#![warn(missing_docs)]

#[cfg(feature = "calibration")]
pub mod calibration;
pub mod host;
pub mod scenario;

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

/// Why a figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Reading the data to draw failed.
    #[error(transparent)]
    Read(#[from] mrldm_mock::trajectory::TrajectoryError),
    /// Drawing failed (a font missing, say).
    #[error("drawing {}: {source}", path.display())]
    Draw {
        /// The image.
        path: PathBuf,
        /// The plotting backend's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Writing the image failed.
    #[error("writing {}: {source}", path.display())]
    Write {
        /// The image.
        path: PathBuf,
        /// The PNG encoder's error (it holds the I/O error).
        #[source]
        source: png::EncodingError,
    },
}

/// What a figure's drawing returns: plotters' errors, boxed.
pub type Drawn = Result<(), Box<dyn std::error::Error + Send + Sync>>;

/// Draws an RGB image of `size` (width, height) with `draw` and writes it to
/// `path` as PNG: the backend of every figure here, for figures of your own.
pub fn png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Drawn,
) -> Result<(), PlotError> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        let drawn = draw(&root).and_then(|()| root.present().map_err(Into::into));
        drawn.map_err(|source| PlotError::Draw { path: path.into(), source })?;
    }
    let write = |source| PlotError::Write { path: path.into(), source };
    let file = std::fs::File::create(path).map_err(|e| write(e.into()))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(write)?;
    writer.write_image_data(&rgb).map_err(write)?;
    writer.finish().map_err(write)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_is_written_as_a_png_of_its_size_and_pixels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("square.png");
        png(&path, (40, 30), |root| {
            root.fill(&WHITE)?;
            root.draw(&Rectangle::new([(0, 0), (9, 9)], RGBColor(213, 94, 0).filled()))?;
            Ok(())
        })
        .unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height, info.color_type), (40, 30, png::ColorType::Rgb));
        assert_eq!(&pixels[..3], &[213, 94, 0], "the square's corner");
        let last = (30 * 40 - 1) * 3;
        assert_eq!(&pixels[last..last + 3], &[255, 255, 255], "the background");
    }

    #[test]
    fn an_unwritable_path_is_a_write_error_naming_it() {
        let path = Path::new("/nonexistent-dir-of-mrldm/figure.png");
        let err = png(path, (4, 4), |root| Ok(root.fill(&WHITE)?)).unwrap_err();
        assert!(matches!(err, PlotError::Write { .. }), "{err:?}");
        assert!(err.to_string().contains("/nonexistent-dir-of-mrldm/figure.png"), "{err}");
    }
}
