//! `ivray cat`: any scene (ASCII, binary, gzip) in, canonical `#Inventor V2.1 ascii` out.
//!
//! `File` includes are read (so errors in them show) but written as the `File` node only, as
//! SGI `ivcat` does.

use crate::common::{self, Failure, ReadArgs};
use ivray::inventor;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `ivray cat`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scene file; `-` reads stdin.
    pub file: PathBuf,
    /// Where to write the ASCII text; `-` (the default) is stdout.
    #[arg(short, long, value_name = "OUT", default_value = "-")]
    pub output: PathBuf,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Runs `ivray cat`.
///
/// # Errors
/// A [`Failure`] when the scene cannot be read or the output cannot be written.
pub fn run(args: &Args) -> Result<(), Failure> {
    let loaded = common::load(&args.file, &args.read)?;
    let text = inventor::write_ascii(&loaded.doc);
    if common::is_dash(&args.output) {
        let mut out = std::io::stdout().lock();
        out.write_all(&text)
            .and_then(|()| out.flush())
            .map_err(|e| Failure(format!("<stdout>: cannot write: {e}")))
    } else {
        std::fs::write(&args.output, &text)
            .map_err(|e| Failure(format!("{}: cannot write: {e}", args.output.display())))
    }
}
