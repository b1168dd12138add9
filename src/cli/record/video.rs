//! `sudav record --video FILE --labels CSV -o DIR`: the import of [`sudav::app::video_import`],
//! and its one-line summary.

use crate::cli::out::outln;
use std::path::Path;
use sudav::app::video_import::{self, Options};

/// Imports `video` with the labels of `csv` as the session `out`.
pub fn run(video: &Path, csv: &Path, out: &Path, overwrite: bool) -> anyhow::Result<()> {
    let opts = Options {
        video: video.to_path_buf(),
        labels: csv.to_path_buf(),
        output: out.to_path_buf(),
        overwrite,
    };
    let r = video_import::run(&opts, &mut |_| {})?;
    outln!(
        "imported {} frames from {} to {} ({} labelled, {} unlabelled{})",
        r.frames,
        video.display(),
        out.display(),
        r.labelled,
        r.frames - r.labelled,
        r.fps.map_or(String::new(), |f| format!(", {f} fps"))
    );
    Ok(())
}
