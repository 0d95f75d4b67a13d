//! `ivray`: the command line of the ivray ray caster for Open Inventor scenes.
//!
//! Each subcommand lives in its own module with an `Args` struct (clap derive) and a
//! `run(&Args) -> Result<(), Failure>`; the `subcommands!` list below ties them together, so a
//! new subcommand is one module plus one line there.

mod common;
mod raytree;

use clap::Parser;
use std::process::ExitCode;

/// Declares the subcommand modules, the clap enum of subcommands and its dispatch, from one list
/// of `Variant => module` pairs.
macro_rules! subcommands {
    ($($(#[$doc:meta])* $variant:ident => $module:ident),* $(,)?) => {
        $(mod $module;)*

        // One value a run: the size of its largest variant costs nothing worth boxing for.
        #[allow(clippy::large_enum_variant)]
        #[derive(clap::Subcommand, Debug)]
        enum Command {
            $($(#[$doc])* $variant($module::Args),)*
        }

        impl Command {
            fn run(&self) -> Result<(), common::Failure> {
                match self {
                    $(Command::$variant(args) => $module::run(args),)*
                }
            }
        }
    };
}

subcommands! {
    /// Ray cast or ray trace a scene to an image (PNG, PPM, EXR or PFM), with optional AOV
    /// images, or print one pixel's ray tree.
    Render => render,
    /// Convert a scene (ASCII, binary or gzip) to canonical `#Inventor V2.1 ascii` text.
    Cat => cat,
    /// Describe a scene: header, encoding, node counts by class, DEF/USE, shapes, includes.
    Info => info,
    /// Look around a scene in the browser: a local page that renders the view the mouse moves.
    View => view,
    /// Put the shards of `render --tile/--crop` back into one image (any output format).
    Merge => merge,
}

/// Ray caster for Open Inventor (.iv) scene files.
#[derive(Parser, Debug)]
#[command(name = "ivray", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("error: {failure}");
            ExitCode::FAILURE
        }
    }
}
