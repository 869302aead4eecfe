//! Checks, their outcomes and the lines the host harness parses.
//!
//! Every check prints one line `VMT check <scenario> <name> <PASS|FAIL|SKIP>
//! <ms>ms <detail>` and every scenario one line `VMT scenario <id> <name>
//! <verdict> <ms>ms <counts>`. A scenario fails when one of its checks
//! fails, is skipped when none failed and one was skipped (a daemon part
//! that is not built), and passes only when every check passed: a skip is
//! never reported as a pass.

use std::path::PathBuf;
use std::time::Instant;

/// Why a check did not pass.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// An assertion about the devices or the daemon did not hold.
    #[error("{0}")]
    Failed(String),
    /// A waited-for condition did not happen in time.
    #[error("timed out after {ms} ms waiting for {what}")]
    Timeout { what: String, ms: u64 },
    /// A file or device operation failed.
    #[error("{call} {path}")]
    Io {
        call: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The USB stack (libusb through rusb) failed.
    #[error("usb: {call}")]
    Usb {
        call: &'static str,
        #[source]
        source: rusb::Error,
    },
    /// A V4L2 call failed.
    #[error("v4l2 {call} on {path}")]
    V4l2 {
        call: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A skeleton track could not be written.
    #[error("track {path}")]
    Track {
        path: PathBuf,
        #[source]
        source: fitmirror::skeleton::TrackError,
    },
    /// An image file could not be decoded.
    #[error("image {path}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
}

impl CheckError {
    /// An I/O error with the call and the path it concerned.
    pub fn io(call: &'static str, path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| CheckError::Io { call, path, source }
    }
}

/// Shorthand for an assertion failure.
pub fn fail<T>(msg: impl Into<String>) -> Result<T, CheckError> {
    Err(CheckError::Failed(msg.into()))
}

/// A check that did not fail.
#[derive(Debug)]
pub enum Outcome {
    Pass(String),
    Skip(String),
}

/// Verdict of a check or scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Pass,
    Fail,
    Skip,
}

impl Verdict {
    fn word(self) -> &'static str {
        match self {
            Verdict::Pass => "PASS",
            Verdict::Fail => "FAIL",
            Verdict::Skip => "SKIP",
        }
    }
}

/// The running record of one scenario.
pub struct Scenario {
    pub id: u8,
    pub name: &'static str,
    start: Instant,
    counts: [u32; 3],
}

impl Scenario {
    pub fn begin(id: u8, name: &'static str) -> Scenario {
        println!("VMT begin {id} {name}");
        Scenario {
            id,
            name,
            start: Instant::now(),
            counts: [0; 3],
        }
    }

    /// Runs one check, prints its line and returns whether it passed.
    pub fn check(&mut self, name: &str, f: impl FnOnce() -> Result<Outcome, CheckError>) -> bool {
        let t = Instant::now();
        let r = f();
        let ms = t.elapsed().as_millis();
        let (verdict, detail) = match r {
            Ok(Outcome::Pass(d)) => (Verdict::Pass, d),
            Ok(Outcome::Skip(d)) => (Verdict::Skip, format!("skipped: {d}")),
            Err(e) => (Verdict::Fail, error_chain(&e)),
        };
        self.counts[verdict as usize] += 1;
        println!(
            "VMT check s{} {name} {} {ms}ms {detail}",
            self.id,
            verdict.word()
        );
        verdict == Verdict::Pass
    }

    /// Records a skipped check without running anything.
    pub fn skip(&mut self, name: &str, reason: &str) {
        self.check(name, || Ok(Outcome::Skip(reason.to_owned())));
    }

    /// Records a failed check without running anything.
    pub fn fail_now(&mut self, name: &str, reason: String) {
        self.check(name, || Err(CheckError::Failed(reason)));
    }

    /// Whether a check of this scenario failed so far.
    pub fn has_failures(&self) -> bool {
        self.counts[Verdict::Fail as usize] > 0
    }

    /// Prints the scenario line and returns the verdict.
    pub fn finish(self) -> Verdict {
        let [pass, fail, skip] = self.counts;
        let verdict = if fail > 0 {
            Verdict::Fail
        } else if skip > 0 || pass == 0 {
            Verdict::Skip
        } else {
            Verdict::Pass
        };
        println!(
            "VMT scenario {} {} {} {}ms checks={} pass={pass} fail={fail} skip={skip}",
            self.id,
            self.name,
            verdict.word(),
            self.start.elapsed().as_millis(),
            pass + fail + skip
        );
        verdict
    }
}

/// An error and all its sources on one line.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(x) = src {
        s.push_str(": ");
        s.push_str(&x.to_string());
        src = x.source();
    }
    s
}
