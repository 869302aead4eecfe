//! gpio-sim chips made through configfs (`Documentation/admin-guide/gpio/gpio-sim.rst`):
//! a chip with named lines whose input level the test sets with the sysfs
//! `pull` attribute, as a button wired to the line would.

use std::fs::File;
use std::io::Read as _;
use std::path::PathBuf;
use std::time::Duration;

use crate::report::{CheckError, fail};
use crate::{sys, util};

const CONFIGFS: &str = "/sys/kernel/config/gpio-sim";

/// A live gpio-sim chip; removed on drop.
pub struct SimChip {
    dir: PathBuf,
    lines: Vec<u32>,
    /// `gpiochipN`.
    pub chip_name: String,
    /// The platform device, `gpio-sim.N`.
    pub dev_name: String,
    pub label: String,
}

impl SimChip {
    /// Creates chip `name` with `num_lines` lines, bank label `label` and
    /// the given (offset, line name) pairs.
    pub fn create(
        name: &str,
        label: &str,
        num_lines: u32,
        named: &[(u32, &str)],
    ) -> Result<SimChip, CheckError> {
        let dir = PathBuf::from(CONFIGFS).join(name);
        let bank = dir.join("bank0");
        std::fs::create_dir_all(&bank).map_err(CheckError::io("mkdir", &bank))?;
        util::write_attr(bank.join("num_lines"), &num_lines.to_string())?;
        util::write_attr(bank.join("label"), label)?;
        let mut lines = Vec::new();
        for &(off, line_name) in named {
            let l = bank.join(format!("line{off}"));
            std::fs::create_dir_all(&l).map_err(CheckError::io("mkdir", &l))?;
            util::write_attr(l.join("name"), line_name)?;
            lines.push(off);
        }
        util::write_attr(dir.join("live"), "1")?;
        let chip_name = util::read_attr(bank.join("chip_name"))?;
        let dev_name = util::read_attr(dir.join("dev_name"))?;
        let dev = PathBuf::from("/dev").join(&chip_name);
        util::wait_until(
            &format!("{}", dev.display()),
            Duration::from_secs(2),
            || dev.exists().then_some(()),
        )?;
        Ok(SimChip {
            dir,
            lines,
            chip_name,
            dev_name,
            label: label.to_owned(),
        })
    }

    pub fn dev_path(&self) -> PathBuf {
        PathBuf::from("/dev").join(&self.chip_name)
    }

    /// Pulls line `offset` up (true) or down (false).
    pub fn pull(&self, offset: u32, up: bool) -> Result<(), CheckError> {
        let p = PathBuf::from("/sys/devices/platform")
            .join(&self.dev_name)
            .join(&self.chip_name)
            .join(format!("sim_gpio{offset}"))
            .join("pull");
        util::write_attr(p, if up { "pull-up" } else { "pull-down" })
    }

    /// A press of an active-low button on `offset`: down for `hold`, then up.
    pub fn press_active_low(&self, offset: u32, hold: Duration) -> Result<(), CheckError> {
        self.pull(offset, false)?;
        std::thread::sleep(hold);
        self.pull(offset, true)
    }
}

impl Drop for SimChip {
    fn drop(&mut self) {
        // Best effort: a chip left behind only matters to later scenarios,
        // which use other names.
        let _ = std::fs::write(self.dir.join("live"), "0");
        for off in &self.lines {
            let _ = std::fs::remove_dir(self.dir.join("bank0").join(format!("line{off}")));
        }
        let _ = std::fs::remove_dir(self.dir.join("bank0"));
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// A line requested through the GPIO v2 character device with edge events.
pub struct EdgeLine {
    file: File,
    path: PathBuf,
}

impl EdgeLine {
    pub fn request(chip: &SimChip, offset: u32) -> Result<EdgeLine, CheckError> {
        let path = chip.dev_path();
        let f = File::open(&path).map_err(CheckError::io("open", &path))?;
        let file = sys::gpio_request_edges(&f, offset, "fitmirror-vmtest")
            .map_err(CheckError::io("GPIO_V2_GET_LINE_IOCTL", &path))?;
        Ok(EdgeLine { file, path })
    }

    /// The next edge event id (rising or falling) within `timeout`.
    pub fn next_edge(&mut self, timeout: Duration) -> Result<u32, CheckError> {
        let ready = sys::poll_readable(&self.file, timeout.as_millis() as i32)
            .map_err(CheckError::io("poll", &self.path))?;
        if !ready {
            return fail(format!(
                "no edge event on {} within {timeout:?}",
                self.path.display()
            ));
        }
        let mut b = [0u8; 48];
        self.file
            .read_exact(&mut b)
            .map_err(CheckError::io("read event", &self.path))?;
        Ok(sys::gpio_event_from_bytes(&b).id)
    }
}
