//! Raw kernel interfaces of the guest test program: fbdev screen info, the
//! GPIO v2 line request, uinput, signals and qemu's isa-debug-exit port.
//! Every structure mirrors a uAPI header named beside it; layouts are
//! checked by size assertions at compile time.

use std::fs::File;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

/// `struct fb_bitfield` (`include/uapi/linux/fb.h`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FbBitfield {
    pub offset: u32,
    pub length: u32,
    pub msb_right: u32,
}

/// `struct fb_var_screeninfo` (`include/uapi/linux/fb.h`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct FbVarScreeninfo {
    pub xres: u32,
    pub yres: u32,
    pub xres_virtual: u32,
    pub yres_virtual: u32,
    pub xoffset: u32,
    pub yoffset: u32,
    pub bits_per_pixel: u32,
    pub grayscale: u32,
    pub red: FbBitfield,
    pub green: FbBitfield,
    pub blue: FbBitfield,
    pub transp: FbBitfield,
    pub nonstd: u32,
    pub activate: u32,
    pub height: u32,
    pub width: u32,
    pub accel_flags: u32,
    /// pixclock, margins, sync lengths, sync, vmode, rotate, colorspace.
    pub timing: [u32; 11],
    pub reserved: [u32; 4],
}

/// `struct fb_fix_screeninfo` (`include/uapi/linux/fb.h`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct FbFixScreeninfo {
    pub id: [u8; 16],
    pub smem_start: u64,
    pub smem_len: u32,
    pub kind: u32,
    pub type_aux: u32,
    pub visual: u32,
    pub xpanstep: u16,
    pub ypanstep: u16,
    pub ywrapstep: u16,
    pub line_length: u32,
    pub mmio_start: u64,
    pub mmio_len: u32,
    pub accel: u32,
    pub capabilities: u16,
    pub reserved: [u16; 2],
}

const _: () = assert!(std::mem::size_of::<FbVarScreeninfo>() == 160);
const _: () = assert!(std::mem::size_of::<FbFixScreeninfo>() == 80);

/// fbdev ioctls (`include/uapi/linux/fb.h`, legacy numbers without size).
const FBIOGET_VSCREENINFO: libc::c_ulong = 0x4600;
const FBIOGET_FSCREENINFO: libc::c_ulong = 0x4602;

/// Reads the variable and fixed screen information of an open fbdev.
pub fn fb_screeninfo(fb: &File) -> io::Result<(FbVarScreeninfo, FbFixScreeninfo)> {
    let mut var = FbVarScreeninfo::default();
    let mut fix = FbFixScreeninfo::default();
    // SAFETY: `fb` is open; both ioctls write exactly one structure of the
    // layout above (sizes asserted) into memory we own.
    let r = unsafe { libc::ioctl(fb.as_raw_fd(), FBIOGET_VSCREENINFO, &mut var) };
    if r < 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: as above.
    let r = unsafe { libc::ioctl(fb.as_raw_fd(), FBIOGET_FSCREENINFO, &mut fix) };
    if r < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok((var, fix))
}

/// `struct gpio_v2_line_attribute` (`include/uapi/linux/gpio.h`).
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct GpioV2LineAttribute {
    id: u32,
    padding: u32,
    value: u64,
}

/// `struct gpio_v2_line_config_attribute`.
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct GpioV2LineConfigAttribute {
    attr: GpioV2LineAttribute,
    mask: u64,
}

/// `struct gpio_v2_line_config`.
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct GpioV2LineConfig {
    flags: u64,
    num_attrs: u32,
    padding: [u32; 5],
    attrs: [GpioV2LineConfigAttribute; 10],
}

/// `struct gpio_v2_line_request`.
#[repr(C)]
#[derive(Clone, Copy)]
struct GpioV2LineRequest {
    offsets: [u32; 64],
    consumer: [u8; 32],
    config: GpioV2LineConfig,
    num_lines: u32,
    event_buffer_size: u32,
    padding: [u32; 5],
    fd: i32,
}

/// `struct gpio_v2_line_event`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct GpioV2LineEvent {
    pub timestamp_ns: u64,
    pub id: u32,
    pub offset: u32,
    pub seqno: u32,
    pub line_seqno: u32,
    pub padding: [u32; 6],
}

const _: () = assert!(std::mem::size_of::<GpioV2LineRequest>() == 592);
const _: () = assert!(std::mem::size_of::<GpioV2LineEvent>() == 48);

/// `_IOWR(0xB4, 0x07, struct gpio_v2_line_request)`.
const GPIO_V2_GET_LINE_IOCTL: libc::c_ulong = 0xC000_0000 | (592 << 16) | (0xB4 << 8) | 0x07;
const GPIO_V2_LINE_FLAG_INPUT: u64 = 1 << 2;
const GPIO_V2_LINE_FLAG_EDGE_RISING: u64 = 1 << 4;
const GPIO_V2_LINE_FLAG_EDGE_FALLING: u64 = 1 << 5;
/// Event ids (`enum gpio_v2_line_event_id`).
pub const GPIO_EVENT_RISING: u32 = 1;
pub const GPIO_EVENT_FALLING: u32 = 2;

/// Requests one line of an open GPIO chip as an input with edge events on
/// both edges; returns the line request's file (read it for events).
pub fn gpio_request_edges(chip: &File, offset: u32, consumer: &str) -> io::Result<File> {
    let mut req = GpioV2LineRequest {
        offsets: [0; 64],
        consumer: [0; 32],
        config: GpioV2LineConfig {
            flags: GPIO_V2_LINE_FLAG_INPUT
                | GPIO_V2_LINE_FLAG_EDGE_RISING
                | GPIO_V2_LINE_FLAG_EDGE_FALLING,
            ..GpioV2LineConfig::default()
        },
        num_lines: 1,
        event_buffer_size: 0,
        padding: [0; 5],
        fd: -1,
    };
    req.offsets[0] = offset;
    let n = consumer.len().min(31);
    req.consumer[..n].copy_from_slice(&consumer.as_bytes()[..n]);
    // SAFETY: `chip` is an open GPIO character device; the ioctl reads and
    // writes one `gpio_v2_line_request` (size asserted) that we own.
    let r = unsafe { libc::ioctl(chip.as_raw_fd(), GPIO_V2_GET_LINE_IOCTL, &mut req) };
    if r < 0 {
        return Err(io::Error::last_os_error());
    }
    if req.fd < 0 {
        return Err(io::Error::other("GPIO_V2_GET_LINE_IOCTL returned no fd"));
    }
    // SAFETY: the kernel returned a new descriptor that nothing else owns.
    Ok(File::from(unsafe { OwnedFd::from_raw_fd(req.fd) }))
}

/// Decodes one `gpio_v2_line_event` from the bytes read from a line request.
pub fn gpio_event_from_bytes(b: &[u8; 48]) -> GpioV2LineEvent {
    let u32_at = |i: usize| u32::from_ne_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    GpioV2LineEvent {
        timestamp_ns: u64::from_ne_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        id: u32_at(8),
        offset: u32_at(12),
        seqno: u32_at(16),
        line_seqno: u32_at(20),
        padding: [0; 6],
    }
}

/// uinput ioctls (`include/uapi/linux/uinput.h`): `_IOW('U', 100, int)`,
/// `_IOW('U', 101, int)`, `_IOW('U', 3, struct uinput_setup)`, `_IO('U', 1)`,
/// `_IO('U', 2)`.
const UI_SET_EVBIT: libc::c_ulong = 0x4004_5564;
const UI_SET_KEYBIT: libc::c_ulong = 0x4004_5565;
const UI_DEV_SETUP: libc::c_ulong = 0x405c_5503;
const UI_DEV_CREATE: libc::c_ulong = 0x5501;
const UI_DEV_DESTROY: libc::c_ulong = 0x5502;
/// `BUS_VIRTUAL` (`include/uapi/linux/input.h`).
const BUS_VIRTUAL: u16 = 0x06;

/// `struct uinput_setup`.
#[repr(C)]
struct UinputSetup {
    bustype: u16,
    vendor: u16,
    product: u16,
    version: u16,
    name: [u8; 80],
    ff_effects_max: u32,
}

const _: () = assert!(std::mem::size_of::<UinputSetup>() == 92);

/// Creates a uinput device named `name` that can send EV_KEY `keys`.
pub fn uinput_create(uinput: &File, name: &str, keys: &[u16]) -> io::Result<()> {
    let fd = uinput.as_raw_fd();
    let check = |r: libc::c_int| {
        if r < 0 {
            Err(io::Error::last_os_error())
        } else {
            Ok(())
        }
    };
    // SAFETY: `fd` is an open /dev/uinput; UI_SET_EVBIT takes an int by value.
    check(unsafe { libc::ioctl(fd, UI_SET_EVBIT, libc::c_int::from(EV_KEY)) })?;
    for &k in keys {
        // SAFETY: as above, UI_SET_KEYBIT takes an int by value.
        check(unsafe { libc::ioctl(fd, UI_SET_KEYBIT, libc::c_int::from(k)) })?;
    }
    let mut setup = UinputSetup {
        bustype: BUS_VIRTUAL,
        vendor: 0x1d6b,
        product: 0x0104,
        version: 1,
        name: [0; 80],
        ff_effects_max: 0,
    };
    let n = name.len().min(79);
    setup.name[..n].copy_from_slice(&name.as_bytes()[..n]);
    // SAFETY: UI_DEV_SETUP reads one `uinput_setup` (size asserted) we own.
    check(unsafe { libc::ioctl(fd, UI_DEV_SETUP, &setup) })?;
    // SAFETY: UI_DEV_CREATE takes no argument.
    check(unsafe { libc::ioctl(fd, UI_DEV_CREATE) })
}

/// Destroys the uinput device created on `uinput`.
pub fn uinput_destroy(uinput: &File) -> io::Result<()> {
    // SAFETY: UI_DEV_DESTROY takes no argument; `uinput` is open.
    let r = unsafe { libc::ioctl(uinput.as_raw_fd(), UI_DEV_DESTROY) };
    if r < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(())
    }
}

/// Event types (`include/uapi/linux/input-event-codes.h`).
pub const EV_SYN: u16 = 0x00;
pub const EV_KEY: u16 = 0x01;

/// `struct input_event` on 64-bit Linux: a 16-byte timeval, type, code, value.
pub const INPUT_EVENT_SIZE: usize = 24;

/// Encodes one `struct input_event` (the kernel stamps the time itself).
pub fn input_event_bytes(kind: u16, code: u16, value: i32) -> [u8; INPUT_EVENT_SIZE] {
    let mut b = [0u8; INPUT_EVENT_SIZE];
    b[16..18].copy_from_slice(&kind.to_ne_bytes());
    b[18..20].copy_from_slice(&code.to_ne_bytes());
    b[20..24].copy_from_slice(&value.to_ne_bytes());
    b
}

/// Decodes type, code and value of one `struct input_event`.
pub fn input_event_fields(b: &[u8]) -> (u16, u16, i32) {
    (
        u16::from_ne_bytes([b[16], b[17]]),
        u16::from_ne_bytes([b[18], b[19]]),
        i32::from_ne_bytes([b[20], b[21], b[22], b[23]]),
    )
}

/// Sends `signal` to process `pid`.
/// Sets `FD_CLOEXEC` on a descriptor opened without it (the `v4l` crate
/// opens devices without `O_CLOEXEC`, so every process started afterwards
/// would inherit them and hold the device open).
pub fn set_cloexec(fd: std::os::fd::RawFd) -> io::Result<()> {
    // SAFETY: fcntl(2) F_SETFD on a descriptor has no memory-safety
    // preconditions; a closed or foreign descriptor only gives EBADF.
    if unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) } < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

pub fn kill(pid: u32, signal: libc::c_int) -> io::Result<()> {
    let pid = libc::pid_t::try_from(pid).map_err(io::Error::other)?;
    // SAFETY: kill(2) has no memory-safety preconditions.
    let r = unsafe { libc::kill(pid, signal) };
    if r < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(())
    }
}

/// Waits for readability of `fd` at most `timeout_ms`; true when readable.
pub fn poll_readable(fd: &impl AsRawFd, timeout_ms: i32) -> io::Result<bool> {
    let mut p = libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    loop {
        // SAFETY: one valid pollfd that we own, count 1.
        let r = unsafe { libc::poll(&mut p, 1, timeout_ms) };
        if r < 0 {
            let e = io::Error::last_os_error();
            if e.kind() == io::ErrorKind::Interrupted {
                continue;
            }
            return Err(e);
        }
        return Ok(r > 0 && p.revents & libc::POLLIN != 0);
    }
}

/// I/O port of qemu's `-device isa-debug-exit,iobase=0xf4,iosize=0x04`:
/// writing byte `v` there ends qemu with exit status `(v << 1) | 1`.
const DEBUG_EXIT_PORT: u16 = 0xf4;

/// Ends the VM with `status` through isa-debug-exit. Returns only on error
/// (no such device: the write is ignored and the caller powers off).
pub fn debug_exit(status: u8) -> io::Error {
    // SAFETY: ioperm(2) only changes this process's I/O permission bitmap.
    let r = unsafe { libc::ioperm(libc::c_ulong::from(DEBUG_EXIT_PORT), 1, 1) };
    if r < 0 {
        return io::Error::last_os_error();
    }
    // SAFETY: the port was granted above; an `out` to it has no effect on
    // this process's memory (qemu either exits or ignores the write).
    unsafe {
        std::arch::asm!("out dx, al", in("dx") DEBUG_EXIT_PORT, in("al") status, options(nomem, nostack));
    }
    io::Error::other("isa-debug-exit did not end the VM")
}
