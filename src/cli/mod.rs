//! Command-line interface: one subcommand per job. Each subcommand's
//! arguments and entry point live beside the code they drive; this module
//! only parses, dispatches and turns errors into exit codes.

use std::process::ExitCode;

pub use crate::util::UsageError;

pub mod bench;
pub mod db;
pub mod demo;
pub mod doctor;
pub mod eval;
pub mod record;
pub mod render;
pub mod replay;
pub mod run;
pub mod status;
pub mod synth;

use clap::{CommandFactory as _, FromArgMatches as _, Parser, Subcommand};

/// Image-based virtual fitting mirror for store kiosks.
#[derive(Debug, Parser)]
#[command(name = "fitmirror", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print a skeleton track's summary (frames, clips, tracked joints) and
    /// optionally convert it to the project's CSV format.
    Track(TrackArgs),
    /// Validate a configuration file without touching any hardware; prints
    /// `FILE:LINE:COL: message` for each problem and exits 1 if there is one.
    CheckConfig(CheckConfigArgs),
    /// Garment databases: build from a capture folder, inspect, verify.
    Db(db::DbArgs),
    /// Synthetic studio: garment captures, shopper recordings, contact sheets.
    Synth(synth::SynthArgs),
    /// List cameras, framebuffers, GPIO chips, input devices and a Kinect,
    /// and whether this user may open them.
    Doctor(doctor::DoctorArgs),
    /// Record colour frames and skeletons into a capture folder.
    Record(record::RecordArgs),
    /// The mirror on the built-in demo: studio data (generated on the first
    /// run), the kiosk pipeline, frames, a contact sheet and a preview out.
    Demo(demo::DemoArgs),
    /// A skeleton recording (and optionally its video) through the pipeline
    /// into PNG frames, with an optional per-frame JSON trace.
    Replay(replay::ReplayArgs),
    /// One composed screen frame, offline: a camera picture and a skeleton
    /// track through the pipeline until the picture settles, as a PNG.
    Render(render::RenderArgs),
    /// Run the kiosk daemon (under systemd: Type=notify, watchdog, SIGHUP reload).
    Run(run::RunArgs),
    /// What the running daemon is doing (state, garment, fps, devices,
    /// recent errors), from its status file; exits 2 when the file is
    /// missing or stale (daemon stopped or wedged).
    Status(status::StatusArgs),
    /// Score the mirror against studio ground truth, with ablations.
    Eval(eval::EvalArgs),
    /// Whole-pipeline throughput and stage latencies on synthetic databases.
    Bench(bench::BenchArgs),
}

/// The command tree of [`Cli`] as the binary parses it: every option whose
/// value is a number takes a negative one after a space
/// (`--cx -12.5`), and every option whose value is a list of numbers
/// (`--sizes 1,2`, a tuple such as `--screen`) takes one that starts with a
/// minus (`--offset -0.19,0.26`). Without this clap reads `-0.19,0.26` as
/// the short flags `-0`, `-.`, ... and only `--offset=-0.19,0.26` works.
/// Lists held as text (`--offset X,Z`, `--size WxH`) carry
/// `allow_hyphen_values` beside their field, since their type does not say
/// what they hold.
pub fn command() -> clap::Command {
    signed_values(Cli::command())
}

/// Parses a command line with [`command`] (what `main` does, for tests).
pub fn try_parse_from<I, T>(args: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let m = command().try_get_matches_from(args)?;
    Cli::from_arg_matches(&m).map_err(|e| e.format(&mut command()))
}

fn signed_values(cmd: clap::Command) -> clap::Command {
    use std::any::TypeId;
    let scalars = [
        TypeId::of::<f32>(),
        TypeId::of::<f64>(),
        TypeId::of::<i8>(),
        TypeId::of::<i16>(),
        TypeId::of::<i32>(),
        TypeId::of::<i64>(),
        TypeId::of::<isize>(),
        TypeId::of::<u8>(),
        TypeId::of::<u16>(),
        TypeId::of::<u32>(),
        TypeId::of::<u64>(),
        TypeId::of::<usize>(),
    ];
    let tuples = [
        TypeId::of::<(u32, u32)>(),
        TypeId::of::<(f32, f32)>(),
        TypeId::of::<[f32; 2]>(),
    ];
    cmd.mut_args(|a| {
        if !a.get_action().takes_values() {
            return a;
        }
        let t = a.get_value_parser().type_id();
        let scalar = scalars.iter().any(|id| t == *id);
        if scalar && a.get_value_delimiter().is_none() {
            // Unsigned ones too: `--frames -5` is then an invalid value
            // for --frames, not an unknown flag `-5`.
            a.allow_negative_numbers(true)
        } else if scalar || tuples.iter().any(|id| t == *id) {
            a.allow_hyphen_values(true)
        } else {
            a
        }
    })
    .mut_subcommands(signed_values)
}

/// Arguments of `fitmirror check-config`.
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// Configuration file(s).
    #[arg(required = true)]
    pub files: Vec<std::path::PathBuf>,
}

fn run_check_config(a: &CheckConfigArgs) -> anyhow::Result<()> {
    let mut bad = 0;
    for f in &a.files {
        let text = match crate::util::files::read_regular_text(f, crate::config::MAX_CONFIG_BYTES) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{}:0:0: cannot read: {e}", f.display());
                bad += 1;
                continue;
            }
        };
        match crate::config::Config::check_all(&text, f) {
            Ok(warnings) => {
                for w in warnings {
                    eprintln!("{}: warning: {w}", f.display());
                }
                if let Err(e) = check_garment_set(&text, f) {
                    eprintln!("{e}");
                    bad += 1;
                    continue;
                }
                crate::outln!("{}: ok", f.display());
            }
            Err(errs) => {
                for e in errs {
                    eprintln!("{e}");
                }
                bad += 1;
            }
        }
    }
    if bad > 0 {
        return Err(UsageError::new(format!(
            "{bad} of {} configuration files are invalid",
            a.files.len()
        ))
        .into());
    }
    Ok(())
}

/// Opens every garment the configuration names, as the daemon would: a
/// refused one is a warning (with its OS error), none usable an error at
/// `garments.dir` / `garments.files`.
fn check_garment_set(text: &str, f: &std::path::Path) -> Result<(), crate::config::ConfigError> {
    use crate::kiosk::pipeline::{no_usable_garment, open_garments_reporting};
    let (cfg, _) = crate::config::Config::from_str(text, f)?;
    let (ok, skipped) = open_garments_reporting(&cfg, false);
    for e in &skipped {
        eprintln!(
            "{}: warning: garment skipped: {}",
            f.display(),
            crate::util::error_chain::ErrorChain(e)
        );
    }
    if cfg.garments.files.is_empty() {
        let path = cfg.garments.dir.join(crate::garment::catalogue::INSTALLED);
        if path.exists()
            && let Err(e) = crate::garment::catalogue::Catalogue::read(&path)
        {
            eprintln!(
                "{}: warning: garment catalogue ignored, folder order used: {}",
                f.display(),
                crate::util::error_chain::ErrorChain(&e)
            );
        }
    }
    if ok.is_empty() {
        return Err(no_usable_garment(&cfg, &skipped));
    }
    Ok(())
}

/// Arguments of `fitmirror track`.
#[derive(Debug, clap::Args)]
pub struct TrackArgs {
    /// Track file: the project's CSV, PRECOG, UTKinect-Action3D, MSR Action3D
    /// (`_skeleton3D.txt`), NTU RGB+D (`.skeleton`), a CSV with a sidecar
    /// `NAME.mapping.toml` (docs/skeleton-formats.md), or the `.jsonl` trace
    /// of `fitmirror replay --depth DIR --trace F.jsonl` (the depth
    /// tracker's skeletons).
    pub input: std::path::PathBuf,
    /// Write the track in the project's CSV format here.
    #[arg(long)]
    pub to_csv: Option<std::path::PathBuf>,
}

fn run_track(a: &TrackArgs) -> anyhow::Result<()> {
    let t = if a.input.extension().is_some_and(|e| e == "jsonl") {
        crate::tracker::recording::trace_track(&a.input).map_err(UsageError::of)?
    } else {
        crate::skeleton::Track::read(&a.input).map_err(UsageError::of)?
    };
    let clips = t.clips.windows(2).filter(|w| w[0] != w[1]).count() + usize::from(!t.is_empty());
    let tracked: usize = t
        .frames
        .iter()
        .map(|s| s.states.iter().filter(|s| s.is_usable()).count())
        .sum();
    let dur = match (t.frames.first(), t.frames.last()) {
        (Some(a), Some(b)) => (b.t_ms - a.t_ms) / 1000.0,
        _ => 0.0,
    };
    crate::outln!(
        "{}: {} frames, {} clips, {:.1} s",
        a.input.display(),
        t.len(),
        clips,
        dur
    );
    if !t.is_empty() {
        crate::outln!(
            "usable joints: {:.1}% of {}",
            100.0 * tracked as f64 / (t.len() * crate::skeleton::JOINT_COUNT) as f64,
            t.len() * crate::skeleton::JOINT_COUNT
        );
        crate::outln!(
            "usable frames (torso tracked): {} of {}",
            t.usable_frames(),
            t.len()
        );
        use crate::skeleton::resample::{DEFAULT_MAX_GAP_MS, PIPELINE_RATE_HZ, resample};
        let (onto, rep) = resample(&t, PIPELINE_RATE_HZ, DEFAULT_MAX_GAP_MS);
        if rep.unchanged {
            crate::outln!(
                "timing: {:.1} ms steps, played as recorded ({PIPELINE_RATE_HZ} Hz)",
                rep.median_step_ms
            );
        } else {
            crate::outln!(
                "timing: median step {:.1} ms ({:.1} Hz); played at {PIPELINE_RATE_HZ} Hz as {} frames, {} of them in gaps over {DEFAULT_MAX_GAP_MS} ms (shopper missing)",
                rep.median_step_ms,
                1000.0 / rep.median_step_ms.max(1e-9),
                onto.len(),
                rep.gap_frames
            );
        }
    }
    if let Some(out) = &a.to_csv {
        t.write_csv(out)?;
        crate::outln!("wrote {}", out.display());
    }
    Ok(())
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Track(a) => run_track(&a),
        Command::CheckConfig(a) => run_check_config(&a),
        Command::Db(a) => db::run(&a),
        Command::Synth(a) => synth::run(&a),
        Command::Doctor(a) => doctor::run(&a),
        Command::Record(a) => record::run(&a),
        Command::Demo(a) => demo::run(&a),
        Command::Replay(a) => replay::run(&a),
        Command::Render(a) => render::run(&a),
        Command::Run(a) => run::run(&a),
        Command::Status(a) => status::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Bench(a) => bench::run(&a),
    }
}

/// Parses `std::env::args`, runs, prints errors with their whole chain and
/// returns the exit code.
pub fn main() -> ExitCode {
    let cli = Cli::from_arg_matches(&command().get_matches())
        .map_err(|e| e.format(&mut command()))
        .unwrap_or_else(|e| e.exit());
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Not eprintln!: a closed stderr must not turn an error into a panic.
            use std::io::Write as _;
            let _ = writeln!(std::io::stderr(), "fitmirror: error: {e:#}");
            if e.downcast_ref::<UsageError>().is_some() {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &str) -> Result<Cli, clap::Error> {
        try_parse_from(std::iter::once("fitmirror").chain(args.split_whitespace()))
    }

    #[test]
    fn synth_depth_takes_the_kinect_quirks() {
        let Command::Synth(s) = parse(
            "synth depth --kinect --furnished --passer-by --mirrored --tilt -4 --fps 15 --motion wave --out o",
        )
        .expect("quirks")
        .command
        else {
            panic!("not synth");
        };
        let synth::SynthCommand::Depth(d) = s.command else {
            panic!("not depth");
        };
        assert!(d.kinect && d.furnished && d.passer_by && d.mirrored);
        assert_eq!((d.tilt, d.fps), (-4.0, 15));
        assert!(parse("synth depth --kinect --no-noise --motion wave --out o").is_err());
    }

    /// Regression: `--offset -0.19,0.26` was refused with "unexpected
    /// argument '-0'"; only `--offset=-0.19,0.26` worked.
    #[test]
    fn negative_numbers_and_lists_are_values_after_a_space() {
        let Command::Synth(s) = parse("synth depth --offset -0.19,0.26 --motion idle --out o")
            .expect("offset")
            .command
        else {
            panic!("not synth");
        };
        let synth::SynthCommand::Depth(d) = s.command else {
            panic!("not depth");
        };
        assert_eq!(d.offset, "-0.19,0.26");
        let Command::Synth(s) =
            parse("synth shopper --height -1.7 --build -1 --motion idle --out o")
                .expect("height")
                .command
        else {
            panic!("not synth");
        };
        let synth::SynthCommand::Shopper(sh) = s.command else {
            panic!("not shopper");
        };
        assert_eq!((sh.height, sh.build), (Some(-1.7), Some(-1.0)));
        // Out-of-range values reach the option's own parser or the
        // command's checks, which name the option.
        for (args, what) in [
            (
                "synth capture --garment dress --frames -5 --motion idle --out o",
                "--frames",
            ),
            ("bench --sizes -1,2", "--sizes"),
            (
                "render --screen -640x480 --config c --camera-frame f --out o",
                "--screen",
            ),
        ] {
            let e = parse(args).expect_err(args);
            assert_eq!(
                e.kind(),
                clap::error::ErrorKind::ValueValidation,
                "{args}: {e}"
            );
            assert!(e.to_string().contains(what), "{args}: {e}");
        }
        for args in [
            "synth capture --garment dress --size -640x480 --motion idle --out o",
            "bench --crop -64x80",
            "eval tracker --size -320x240",
        ] {
            parse(args).unwrap_or_else(|e| panic!("{args}: {e}"));
        }
        // A flag after an option that wants a number is still a flag.
        let e = parse("synth shopper --height --quiet --motion idle --out o").expect_err("flag");
        assert_ne!(e.kind(), clap::error::ErrorKind::ValueValidation, "{e}");
    }

    #[test]
    fn every_number_option_takes_a_negative_value() {
        fn walk(c: &clap::Command, path: &str, seen: &mut usize) {
            for a in c.get_arguments() {
                let t = a.get_value_parser().type_id();
                if a.get_action().takes_values()
                    && (t == std::any::TypeId::of::<f32>() || t == std::any::TypeId::of::<u32>())
                {
                    *seen += 1;
                    assert!(
                        a.is_allow_negative_numbers_set() || a.is_allow_hyphen_values_set(),
                        "{path} --{}",
                        a.get_id()
                    );
                }
            }
            for s in c.get_subcommands() {
                walk(s, &format!("{path} {}", s.get_name()), seen);
            }
        }
        let mut seen = 0;
        walk(&command(), "fitmirror", &mut seen);
        assert!(seen > 10, "{seen}");
    }
}
