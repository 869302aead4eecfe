//! Kinect v1 motor, LED and accelerometer over libusb (rusb): model 1414,
//! the motor device `045e:02b0`.
//!
//! Owns: the encoding of the three vendor control transfers on endpoint 0
//! as libfreenect's `src/tilt.c` documents them (set tilt: request type
//! 0x40, request 0x31, wValue = 2 x degrees as i16; set LED: 0x40 / 0x06,
//! wValue = LED mode; read state: 0xC0 / 0x32, 10 bytes back), the parse of
//! the state reply, a [`ControlTransport`] trait so the encoding is tested
//! without a device, and [`KinectMotor`], the daemon's handle: optional tilt
//! when the device appears, the LED following the kiosk state, absence and
//! unplugging logged once and never fatal, reopening with back-off. The
//! daemon calls [`KinectMotor::set_light`] every frame: an open motor is
//! asked for its state every [`MOTOR_CHECK_PERIOD`] so that an unplug is
//! noticed (and a replug restores tilt and LED) even while the kiosk state,
//! and so the LED, stays the same.
//!
//! Out of scope: model 1473 and Kinect for Windows. Their motor and LED are
//! driven through the audio device (`045e:02be`/`02c3`/`02bb`) with bulk
//! commands that only work after the audio firmware from Microsoft's SDK has
//! been uploaded (libfreenect's `freenect_set_tilt_degs_alt`); we do not
//! ship that firmware. [`KinectMotor`] says so once in the log and carries on.
//!
//! Invariants: tilt requests are clamped to the motor's +-31 degrees
//! (libfreenect `MAX_TILT_ANGLE`/`MIN_TILT_ANGLE`) and a NaN is refused; the
//! LED is only written when the requested mode changes; no call panics on a
//! USB error. Must never: make a missing Kinect an error for the daemon.

use crate::util::param::ParamError;
use std::time::{Duration, Instant};

use super::reopen::Reopener;

/// USB vendor id of Microsoft.
pub const VID_MICROSOFT: u16 = 0x045e;
/// Kinect v1 model 1414: motor, LED and accelerometer.
pub const PID_MOTOR: u16 = 0x02b0;
/// Kinect v1 model 1414: audio (microphone array).
pub const PID_AUDIO: u16 = 0x02ad;
/// Kinect v1 model 1414: camera (colour, depth); `gspca_kinect` binds it.
pub const PID_CAMERA: u16 = 0x02ae;
/// Kinect for Windows / model 1473 camera (`gspca_kinect` binds it too).
pub const PID_K4W_CAMERA: u16 = 0x02bf;
/// Kinect for Windows / model 1473 audio, before and after firmware upload
/// (libfreenect `usb_libusb10.h`).
pub const PID_K4W_AUDIO: [u16; 3] = [0x02be, 0x02c3, 0x02bb];

/// bmRequestType of a vendor request to the device, host to device.
pub const REQUEST_TYPE_OUT: u8 = 0x40;
/// bmRequestType of a vendor request to the device, device to host.
pub const REQUEST_TYPE_IN: u8 = 0xC0;
/// Set the tilt (wValue = 2 x degrees, signed).
pub const REQUEST_SET_TILT: u8 = 0x31;
/// Set the LED (wValue = [`Led`] mode).
pub const REQUEST_SET_LED: u8 = 0x06;
/// Read accelerometer, tilt angle and motor status (10 bytes).
pub const REQUEST_GET_STATE: u8 = 0x32;
/// Length of the state reply.
pub const STATE_LEN: usize = 10;
/// Tilt range of the motor, degrees (libfreenect `tilt.c`).
pub const MAX_TILT_DEG: f64 = 31.0;
/// See [`MAX_TILT_DEG`].
pub const MIN_TILT_DEG: f64 = -31.0;
/// Accelerometer counts per g: the KXSD9 datasheet figure libfreenect uses
/// (`FREENECT_COUNTS_PER_G`).
pub const ACCEL_COUNTS_PER_G: f64 = 819.0;
/// The state reply's tilt byte while the angle is unknown (motor moving),
/// per the OpenKinect protocol notes.
pub const TILT_ANGLE_UNKNOWN: i8 = -128;
/// Timeout of one control transfer.
pub const CONTROL_TIMEOUT: Duration = Duration::from_millis(500);
/// Longest wait between attempts to find an absent or unplugged Kinect.
pub const MOTOR_REOPEN_MAX: Duration = Duration::from_secs(30);
/// How often an open motor's state is read to notice an unplug: a write
/// only happens on a state change, and libusb reports a vanished device
/// only to a transfer.
pub const MOTOR_CHECK_PERIOD: Duration = Duration::from_secs(1);

/// One control transfer's setup fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlRequest {
    pub request_type: u8,
    pub request: u8,
    pub value: u16,
    pub index: u16,
}

/// LED modes of the model 1414 (libfreenect `freenect_led_options`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum Led {
    Off = 0,
    Green = 1,
    Red = 2,
    Yellow = 3,
    BlinkGreen = 4,
    BlinkRedYellow = 6,
}

/// Motor status byte of the state reply (libfreenect `freenect_tilt_status_code`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum MotorStatus {
    Stopped,
    /// Stopped at a mechanical limit.
    AtLimit,
    Moving,
    Unknown(u8),
}

impl MotorStatus {
    /// From the reply byte (0x00, 0x01, 0x04).
    pub const fn from_byte(b: u8) -> Self {
        match b {
            0x00 => MotorStatus::Stopped,
            0x01 => MotorStatus::AtLimit,
            0x04 => MotorStatus::Moving,
            other => MotorStatus::Unknown(other),
        }
    }
}

/// The decoded state reply.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TiltState {
    /// Raw accelerometer counts, x, y, z.
    pub accel_raw: [i16; 3],
    /// Acceleration in g (counts / [`ACCEL_COUNTS_PER_G`]).
    pub accel_g: [f64; 3],
    /// Tilt angle in degrees, `None` while unknown.
    pub tilt_deg: Option<f64>,
    pub status: MotorStatus,
}

/// What went wrong talking to the Kinect motor.
#[derive(Debug, thiserror::Error)]
pub enum KinectError {
    #[error("no Kinect motor device {VID_MICROSOFT:04x}:{PID_MOTOR:04x} found")]
    NotFound,
    #[error("Kinect motor: {call} failed")]
    Usb {
        call: &'static str,
        #[source]
        source: rusb::Error,
    },
    #[error("Kinect motor: state reply of {got} bytes, expected {STATE_LEN}")]
    ShortState { got: usize },
    #[error("tilt angle {0} is not a number")]
    BadTilt(f64),
}

impl KinectError {
    /// True when the device went away (unplugged).
    pub fn is_gone(&self) -> bool {
        matches!(
            self,
            KinectError::NotFound
                | KinectError::Usb {
                    source: rusb::Error::NoDevice | rusb::Error::NotFound | rusb::Error::Io,
                    ..
                }
        )
    }
}

/// Clamps a tilt to the motor's range; NaN is refused.
pub fn clamp_tilt_deg(deg: f64) -> Result<f64, KinectError> {
    if deg.is_nan() {
        return Err(KinectError::BadTilt(deg));
    }
    Ok(deg.clamp(MIN_TILT_DEG, MAX_TILT_DEG))
}

/// The set-tilt request for `deg` degrees (clamped, rounded to the half
/// degree the wValue can express); returns the request and the angle sent.
pub fn tilt_request(deg: f64) -> Result<(ControlRequest, f64), KinectError> {
    let deg = clamp_tilt_deg(deg)?;
    let half_degrees = (deg * 2.0).round() as i16;
    Ok((
        ControlRequest {
            request_type: REQUEST_TYPE_OUT,
            request: REQUEST_SET_TILT,
            value: half_degrees as u16,
            index: 0,
        },
        half_degrees as f64 / 2.0,
    ))
}

/// The set-LED request.
pub const fn led_request(led: Led) -> ControlRequest {
    ControlRequest {
        request_type: REQUEST_TYPE_OUT,
        request: REQUEST_SET_LED,
        value: led as u16,
        index: 0,
    }
}

/// The read-state request (reply: [`STATE_LEN`] bytes).
pub const fn state_request() -> ControlRequest {
    ControlRequest {
        request_type: REQUEST_TYPE_IN,
        request: REQUEST_GET_STATE,
        value: 0,
        index: 0,
    }
}

/// Parses the state reply: bytes 2..8 the accelerometer x, y, z as
/// big-endian i16, byte 8 the tilt in half degrees (i8), byte 9 the status.
pub fn parse_state(reply: &[u8]) -> Result<TiltState, KinectError> {
    if reply.len() < STATE_LEN {
        return Err(KinectError::ShortState { got: reply.len() });
    }
    let be = |i: usize| i16::from_be_bytes([reply[i], reply[i + 1]]);
    let raw = [be(2), be(4), be(6)];
    let tilt = reply[8] as i8;
    Ok(TiltState {
        accel_raw: raw,
        accel_g: raw.map(|c| c as f64 / ACCEL_COUNTS_PER_G),
        tilt_deg: (tilt != TILT_ANGLE_UNKNOWN).then_some(tilt as f64 / 2.0),
        status: MotorStatus::from_byte(reply[9]),
    })
}

/// Control transfers on endpoint 0; the real one is rusb, tests record.
pub trait ControlTransport: Send {
    /// A host-to-device transfer; returns the bytes written.
    fn control_out(&mut self, req: ControlRequest, data: &[u8]) -> Result<usize, rusb::Error>;
    /// A device-to-host transfer into `buf`; returns the bytes read.
    fn control_in(&mut self, req: ControlRequest, buf: &mut [u8]) -> Result<usize, rusb::Error>;
}

impl<T: ControlTransport + ?Sized> ControlTransport for Box<T> {
    fn control_out(&mut self, req: ControlRequest, data: &[u8]) -> Result<usize, rusb::Error> {
        (**self).control_out(req, data)
    }
    fn control_in(&mut self, req: ControlRequest, buf: &mut [u8]) -> Result<usize, rusb::Error> {
        (**self).control_in(req, buf)
    }
}

/// The model 1414 motor device opened through rusb.
pub struct RusbTransport {
    handle: rusb::DeviceHandle<rusb::Context>,
}

impl RusbTransport {
    /// Opens the first `045e:02b0` device.
    pub fn open() -> Result<Self, KinectError> {
        use rusb::UsbContext as _;
        let usb = |call| move |source| KinectError::Usb { call, source };
        let ctx = rusb::Context::new().map_err(usb("libusb_init"))?;
        for dev in ctx.devices().map_err(usb("libusb_get_device_list"))?.iter() {
            let Ok(d) = dev.device_descriptor() else {
                continue;
            };
            if (d.vendor_id(), d.product_id()) == (VID_MICROSOFT, PID_MOTOR) {
                let handle = dev.open().map_err(usb("libusb_open"))?;
                return Ok(RusbTransport { handle });
            }
        }
        Err(KinectError::NotFound)
    }
}

impl ControlTransport for RusbTransport {
    fn control_out(&mut self, req: ControlRequest, data: &[u8]) -> Result<usize, rusb::Error> {
        self.handle.write_control(
            req.request_type,
            req.request,
            req.value,
            req.index,
            data,
            CONTROL_TIMEOUT,
        )
    }

    fn control_in(&mut self, req: ControlRequest, buf: &mut [u8]) -> Result<usize, rusb::Error> {
        self.handle.read_control(
            req.request_type,
            req.request,
            req.value,
            req.index,
            buf,
            CONTROL_TIMEOUT,
        )
    }
}

/// Tilt, LED and state over any transport.
pub struct KinectDevice<T: ControlTransport> {
    transport: T,
}

impl<T: ControlTransport> KinectDevice<T> {
    pub fn new(transport: T) -> Self {
        KinectDevice { transport }
    }

    /// Tilts to `deg` (clamped); returns the angle sent.
    pub fn set_tilt_deg(&mut self, deg: f64) -> Result<f64, KinectError> {
        let (req, sent) = tilt_request(deg)?;
        self.transport
            .control_out(req, &[])
            .map_err(|source| KinectError::Usb {
                call: "set tilt (0x40/0x31)",
                source,
            })?;
        Ok(sent)
    }

    /// Sets the LED mode.
    pub fn set_led(&mut self, led: Led) -> Result<(), KinectError> {
        self.transport
            .control_out(led_request(led), &[])
            .map_err(|source| KinectError::Usb {
                call: "set LED (0x40/0x06)",
                source,
            })?;
        Ok(())
    }

    /// Reads accelerometer, tilt and motor status.
    pub fn read_state(&mut self) -> Result<TiltState, KinectError> {
        let mut buf = [0u8; STATE_LEN];
        let n = self
            .transport
            .control_in(state_request(), &mut buf)
            .map_err(|source| KinectError::Usb {
                call: "read state (0xC0/0x32)",
                source,
            })?;
        parse_state(&buf[..n])
    }

    /// The transport (tests inspect what was sent).
    pub fn transport(&self) -> &T {
        &self.transport
    }
}

/// What the kiosk is doing, as the LED shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KioskLight {
    /// Waiting for a shopper: blinking green.
    Attract,
    /// Showing a garment on a shopper: green.
    Fitting,
    /// Something needs staff: red.
    Fault,
    /// Shutting down: off.
    Off,
}

impl KioskLight {
    /// The LED mode for this state.
    pub const fn led(self) -> Led {
        match self {
            KioskLight::Attract => Led::BlinkGreen,
            KioskLight::Fitting => Led::Green,
            KioskLight::Fault => Led::Red,
            KioskLight::Off => Led::Off,
        }
    }
}

/// Options of the Kinect motor handle.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KinectMotorOptions {
    /// Look for the motor device at all.
    pub enabled: bool,
    /// Tilt to this angle (degrees, clamped to +-31) whenever the device appears.
    pub tilt_deg: Option<f64>,
    /// Drive the LED from the kiosk state.
    pub led: bool,
}

impl Default for KinectMotorOptions {
    fn default() -> Self {
        KinectMotorOptions {
            enabled: true,
            tilt_deg: None,
            led: true,
        }
    }
}

impl KinectMotorOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self.tilt_deg {
            Some(t) if !(MIN_TILT_DEG..=MAX_TILT_DEG).contains(&t) => Err(ParamError::new(
                "tilt_deg",
                format!("tilt_deg = {t}: must be between {MIN_TILT_DEG} and {MAX_TILT_DEG}"),
            )),
            _ => Ok(()),
        }
    }
}

type Opener = Box<dyn FnMut() -> Result<Box<dyn ControlTransport>, KinectError> + Send>;

/// The daemon's Kinect motor: never fails, logs absence and loss once,
/// reopens with back-off, and keeps the LED in step with the kiosk.
pub struct KinectMotor {
    opts: KinectMotorOptions,
    opener: Opener,
    dev: Option<KinectDevice<Box<dyn ControlTransport>>>,
    reopen: Reopener,
    light: Option<KioskLight>,
    /// The light last written to the device (None after a reopen).
    shown: Option<KioskLight>,
    absence_logged: bool,
    /// When the open device last answered (opened, written or read).
    last_seen: Option<Instant>,
}

impl KinectMotor {
    /// Looks for the real device through rusb (now and later, with back-off).
    pub fn open(opts: KinectMotorOptions) -> Self {
        Self::with_opener(
            opts,
            Box::new(|| RusbTransport::open().map(|t| Box::new(t) as Box<dyn ControlTransport>)),
        )
    }

    /// Uses `opener` to reach the device (tests pass a fake).
    pub fn with_opener(opts: KinectMotorOptions, opener: Opener) -> Self {
        let mut m = KinectMotor {
            opts,
            opener,
            dev: None,
            reopen: Reopener::new(super::reopen::REOPEN_INITIAL, MOTOR_REOPEN_MAX),
            light: None,
            shown: None,
            absence_logged: false,
            last_seen: None,
        };
        m.ensure_open(Instant::now());
        m
    }

    /// True while the motor device is open.
    pub fn is_present(&self) -> bool {
        self.dev.is_some()
    }

    fn ensure_open(&mut self, now: Instant) {
        if !self.opts.enabled || self.dev.is_some() {
            return;
        }
        match self.reopen.attempt(now, &mut self.opener) {
            None => {}
            Some(Ok(t)) => {
                tracing::info!("Kinect motor {VID_MICROSOFT:04x}:{PID_MOTOR:04x} found");
                self.absence_logged = false;
                self.shown = None;
                let mut dev = KinectDevice::new(t);
                if let Some(deg) = self.opts.tilt_deg {
                    match dev.set_tilt_deg(deg) {
                        Ok(sent) => tracing::info!(tilt_deg = sent, "Kinect tilted"),
                        Err(e) => tracing::warn!(error = %e, "Kinect tilt failed"),
                    }
                }
                self.dev = Some(dev);
                self.last_seen = Some(now);
            }
            Some(Err(e)) if !self.absence_logged => {
                self.absence_logged = true;
                if is_unsupported_kinect_present() {
                    tracing::warn!(
                        "a Kinect model 1473 / Kinect for Windows is attached: its motor \
                         and LED need Microsoft's audio firmware and are not supported; \
                         tilt and LED stay off"
                    );
                } else {
                    tracing::info!(error = %e, "no Kinect motor: tilt and LED disabled, will keep looking");
                }
            }
            Some(Err(_)) => {}
        }
    }

    fn lost(&mut self, e: &KinectError, now: Instant) {
        if self.dev.take().is_some() {
            tracing::warn!(error = %e, "Kinect motor lost; will reopen with back-off");
            self.absence_logged = true;
            self.shown = None;
            self.last_seen = None;
            self.reopen.failed(now);
        }
    }

    /// Shows the kiosk state on the LED (see [`KinectMotor::tick`]). Cheap
    /// to call every frame.
    pub fn set_light(&mut self, light: KioskLight) {
        self.light = Some(light);
        self.tick(Instant::now());
    }

    /// Reopens the device when an attempt is due (tilting it again), reads
    /// its state when [`MOTOR_CHECK_PERIOD`] has passed since it last
    /// answered (an unplug is logged once and the device dropped), and
    /// writes the LED when the light asked for differs from the one shown.
    pub fn tick(&mut self, now: Instant) {
        self.ensure_open(now);
        let Some(dev) = self.dev.as_mut() else {
            return;
        };
        if self
            .last_seen
            .is_none_or(|t| now.saturating_duration_since(t) >= MOTOR_CHECK_PERIOD)
        {
            match dev.read_state() {
                Ok(_) => self.last_seen = Some(now),
                Err(e) if e.is_gone() => {
                    self.lost(&e, now);
                    return;
                }
                Err(e) => {
                    // Answered, if oddly: the device is still there.
                    self.last_seen = Some(now);
                    tracing::debug!(error = %e, "Kinect state read failed");
                }
            }
        }
        let Some(light) = self.light.filter(|_| self.opts.led) else {
            return;
        };
        if self.shown == Some(light) {
            return;
        }
        let Some(dev) = self.dev.as_mut() else {
            return;
        };
        match dev.set_led(light.led()) {
            Ok(()) => {
                self.shown = Some(light);
                self.last_seen = Some(now);
            }
            Err(e) => self.lost(&e, now),
        }
    }

    /// Reads the state, `None` when the device is absent or the read failed.
    pub fn state(&mut self) -> Option<TiltState> {
        self.ensure_open(Instant::now());
        let r = self.dev.as_mut()?.read_state();
        match r {
            Ok(s) => Some(s),
            Err(e) => {
                if e.is_gone() {
                    self.lost(&e, Instant::now());
                } else {
                    tracing::debug!(error = %e, "Kinect state read failed");
                }
                None
            }
        }
    }

    /// The light last asked for.
    pub fn light(&self) -> Option<KioskLight> {
        self.light
    }
}

/// True when a model 1473 / Kinect for Windows (camera or audio id) is on the bus.
pub fn is_unsupported_kinect_present() -> bool {
    use rusb::UsbContext as _;
    let Ok(ctx) = rusb::Context::new() else {
        return false;
    };
    let Ok(list) = ctx.devices() else {
        return false;
    };
    list.iter().any(|d| {
        d.device_descriptor().is_ok_and(|d| {
            d.vendor_id() == VID_MICROSOFT
                && (d.product_id() == PID_K4W_CAMERA || PID_K4W_AUDIO.contains(&d.product_id()))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_encoding_clamps_and_doubles() {
        let (r, sent) = tilt_request(10.0).unwrap();
        assert_eq!(
            r,
            ControlRequest {
                request_type: 0x40,
                request: 0x31,
                value: 20,
                index: 0
            }
        );
        assert_eq!(sent, 10.0);
        let (r, sent) = tilt_request(-5.25).unwrap();
        assert_eq!(r.value, (-11i16) as u16);
        assert_eq!(r.value, 0xFFF5);
        assert_eq!(sent, -5.5);
        assert_eq!(tilt_request(45.0).unwrap().0.value, 62);
        assert_eq!(tilt_request(-90.0).unwrap().0.value, (-62i16) as u16);
        assert!(tilt_request(f64::NAN).is_err());
    }

    #[test]
    fn led_and_state_requests() {
        assert_eq!(
            led_request(Led::BlinkGreen),
            ControlRequest {
                request_type: 0x40,
                request: 0x06,
                value: 4,
                index: 0
            }
        );
        assert_eq!(led_request(Led::BlinkRedYellow).value, 6);
        assert_eq!(state_request().request_type, 0xC0);
        assert_eq!(state_request().request, 0x32);
    }

    #[test]
    fn state_reply_parses_big_endian_counts() {
        // x = 0x0333 = 819 (1 g), y = 0xFCCD = -819, z = 0x0000, tilt -20 half
        // degrees (-10 deg), status moving.
        let reply = [0, 0, 0x03, 0x33, 0xFC, 0xCD, 0x00, 0x00, 0xEC, 0x04];
        let s = parse_state(&reply).unwrap();
        assert_eq!(s.accel_raw, [819, -819, 0]);
        assert_eq!(s.accel_g, [1.0, -1.0, 0.0]);
        assert_eq!(s.tilt_deg, Some(-10.0));
        assert_eq!(s.status, MotorStatus::Moving);
        let mut unknown = reply;
        unknown[8] = 0x80;
        unknown[9] = 0x01;
        let s = parse_state(&unknown).unwrap();
        assert_eq!(s.tilt_deg, None);
        assert_eq!(s.status, MotorStatus::AtLimit);
        assert!(matches!(
            parse_state(&reply[..9]),
            Err(KinectError::ShortState { got: 9 })
        ));
    }

    /// A motor on a bus that can be unplugged: it records every transfer
    /// and answers `NoDevice` while unplugged; the opener finds it only
    /// while plugged.
    #[derive(Clone, Default)]
    struct Bus {
        plugged: std::sync::Arc<std::sync::atomic::AtomicBool>,
        seen: std::sync::Arc<std::sync::Mutex<Vec<ControlRequest>>>,
    }

    impl ControlTransport for Bus {
        fn control_out(&mut self, req: ControlRequest, _: &[u8]) -> Result<usize, rusb::Error> {
            if !self.plugged.load(std::sync::atomic::Ordering::SeqCst) {
                return Err(rusb::Error::NoDevice);
            }
            self.seen.lock().unwrap().push(req);
            Ok(0)
        }
        fn control_in(
            &mut self,
            req: ControlRequest,
            buf: &mut [u8],
        ) -> Result<usize, rusb::Error> {
            if !self.plugged.load(std::sync::atomic::Ordering::SeqCst) {
                return Err(rusb::Error::NoDevice);
            }
            self.seen.lock().unwrap().push(req);
            buf[..STATE_LEN].copy_from_slice(&[0, 0, 0, 0, 0x03, 0x33, 0, 0, 20, 0]);
            Ok(STATE_LEN)
        }
    }

    impl Bus {
        fn plug(&self, on: bool) {
            self.plugged.store(on, std::sync::atomic::Ordering::SeqCst);
        }
        /// The commands (tilt, LED) seen since the last call, as (request, value).
        fn take_commands(&self) -> Vec<(u8, u16)> {
            std::mem::take(&mut *self.seen.lock().unwrap())
                .into_iter()
                .filter(|r| r.request_type == REQUEST_TYPE_OUT)
                .map(|r| (r.request, r.value))
                .collect()
        }
    }

    #[test]
    fn unplug_is_noticed_without_a_state_change_and_replug_restores_tilt_and_led() {
        let bus = Bus::default();
        bus.plug(true);
        let b = bus.clone();
        let opts = KinectMotorOptions {
            enabled: true,
            tilt_deg: Some(10.0),
            led: true,
        };
        let mut m = KinectMotor::with_opener(
            opts,
            Box::new(move || {
                if b.plugged.load(std::sync::atomic::Ordering::SeqCst) {
                    Ok(Box::new(b.clone()) as Box<dyn ControlTransport>)
                } else {
                    Err(KinectError::NotFound)
                }
            }),
        );
        let t0 = Instant::now();
        m.light = Some(KioskLight::Fitting);
        m.tick(t0);
        assert_eq!(
            bus.take_commands(),
            [(REQUEST_SET_TILT, 20), (REQUEST_SET_LED, 1)]
        );
        // The same light every frame: no further command.
        for ms in [10, 20, 500] {
            m.tick(t0 + Duration::from_millis(ms));
        }
        assert_eq!(bus.take_commands(), []);
        // Unplugged while the kiosk state (and so the light) stays the same:
        // the periodic state read notices it.
        bus.plug(false);
        m.tick(t0 + Duration::from_millis(900));
        assert!(m.is_present(), "checked only once per MOTOR_CHECK_PERIOD");
        let gone_at = t0 + MOTOR_CHECK_PERIOD + Duration::from_millis(1);
        m.tick(gone_at);
        assert!(!m.is_present());
        // Plugged back: the next due attempt reopens, tilts and sets the LED again.
        bus.plug(true);
        m.tick(gone_at + Duration::from_millis(1));
        assert!(!m.is_present(), "not before the back-off delay");
        m.tick(gone_at + super::super::reopen::REOPEN_INITIAL);
        assert!(m.is_present());
        assert_eq!(
            bus.take_commands(),
            [(REQUEST_SET_TILT, 20), (REQUEST_SET_LED, 1)]
        );
        // A state change writes the LED once.
        m.light = Some(KioskLight::Fault);
        m.tick(gone_at + super::super::reopen::REOPEN_INITIAL);
        m.tick(gone_at + super::super::reopen::REOPEN_INITIAL);
        assert_eq!(bus.take_commands(), [(REQUEST_SET_LED, 2)]);
    }

    #[test]
    fn light_maps_to_led_modes() {
        assert_eq!(KioskLight::Fitting.led(), Led::Green);
        assert_eq!(KioskLight::Attract.led(), Led::BlinkGreen);
        assert_eq!(KioskLight::Fault.led(), Led::Red);
        assert_eq!(KioskLight::Off.led(), Led::Off);
        let bad = KinectMotorOptions {
            tilt_deg: Some(40.0),
            ..KinectMotorOptions::default()
        };
        assert!(bad.validate().unwrap_err().msg.contains("tilt_deg"));
    }
}
