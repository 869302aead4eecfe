//! The display end of the pipeline: the configured [`Display`] and the
//! converter from the pipeline's camera-size RGBA frame into the display's
//! own layout (pixel format, stride, rotation, mirroring, scaling).
//!
//! Mirroring happens here and only here: everything before works in camera
//! orientation (the garment is placed on the camera image as it was
//! captured), and the converter flips the finished frame once. Text that must
//! read correctly on screen is therefore drawn into the frame (or the text
//! layer) pre-flipped (see `Pipeline::overlay`).
//!
//! In the steady state the converter also composites: [`Output::show_screen`]
//! takes the pipeline's [`ScreenFrame`] (the delayed camera frame with the
//! garment and text layers) and writes the back buffer in one pass.

use crate::config::Config;
use crate::config::{DisplayKind, ScaleKind};
use crate::hw::DeviceError;
use crate::hw::Display;
use crate::hw::display_file::{FileDisplay, NullDisplay, PngDisplay, PngOptions};
use crate::hw::fbdev::{FbDisplay, FbOptions};
use crate::imaging::RgbaImage;
use crate::imaging::convert::{ConvertError, ConvertParams, Converter, Fit};
use crate::imaging::pixfmt::FrameLayout;
use crate::imaging::simd::SimdLevel;
use crate::kiosk::pipeline::ScreenFrame;

/// Why the output could not be set up or used.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(transparent)]
    Device(#[from] DeviceError),
    #[error("display {device}: {source}")]
    Convert {
        device: String,
        #[source]
        source: ConvertError,
    },
}

/// A display and its converter.
pub struct Output {
    display: Box<dyn Display>,
    converter: Converter,
}

/// The converter settings the configuration asks for.
pub fn convert_params(cfg: &Config) -> ConvertParams {
    let d = &cfg.display;
    ConvertParams {
        rotation_deg: d.rotation as u16,
        mirror: d.mirror,
        fit: match d.scale {
            ScaleKind::Cover => Fit::Cover,
            ScaleKind::Contain => Fit::Contain,
        },
        ..ConvertParams::default()
    }
}

impl Output {
    /// Opens the configured display for frames of `src_w` x `src_h`.
    pub fn open(
        cfg: &Config,
        src_w: u32,
        src_h: u32,
        level: SimdLevel,
    ) -> Result<Output, OutputError> {
        let d = &cfg.display;
        let (sw, sh) = if d.width == 0 || d.height == 0 {
            match d.rotation {
                90 | 270 => (src_h, src_w),
                _ => (src_w, src_h),
            }
        } else {
            (d.width, d.height)
        };
        let display: Box<dyn Display> = match d.kind {
            DisplayKind::Fbdev => Box::new(FbDisplay::open(
                &d.device,
                &FbOptions {
                    vsync: d.vsync,
                    ..FbOptions::default()
                },
            )?),
            DisplayKind::File => {
                Box::new(FileDisplay::create(&d.path, FrameLayout::xrgb8888(sw, sh))?)
            }
            DisplayKind::Png => Box::new(PngDisplay::new(
                &d.path,
                sw,
                sh,
                &PngOptions {
                    every: d.every_n,
                    ..PngOptions::default()
                },
            )?),
            DisplayKind::None => Box::new(NullDisplay::new(FrameLayout::xrgb8888(sw, sh))),
        };
        Output::with_display(display, cfg, src_w, src_h, level)
    }

    /// Wraps an already opened display (tests, the demo).
    pub fn with_display(
        display: Box<dyn Display>,
        cfg: &Config,
        src_w: u32,
        src_h: u32,
        level: SimdLevel,
    ) -> Result<Output, OutputError> {
        let layout = display.layout();
        let converter = Converter::new(src_w, src_h, &layout, &convert_params(cfg), level)
            .map_err(|source| OutputError::Convert {
                device: display.describe(),
                source,
            })?;
        Ok(Output { display, converter })
    }

    /// True when the converter flips the picture horizontally.
    pub fn is_mirrored(&self) -> bool {
        self.converter.is_mirrored()
    }

    /// Converts `frame` into the display's back buffer and shows it.
    pub fn show(&mut self, frame: &RgbaImage) -> Result<(), OutputError> {
        if let Err(source) = self
            .converter
            .convert(&frame.view(), self.display.back_buffer())
        {
            return Err(OutputError::Convert {
                device: self.display.describe(),
                source,
            });
        }
        self.display.present()?;
        Ok(())
    }

    /// Converts the pipeline's screen frame (compositing its layers on the
    /// way) into the display's back buffer and shows it. Allocates nothing.
    pub fn show_screen(&mut self, frame: &ScreenFrame<'_>) -> Result<(), OutputError> {
        if let Err(source) = frame.convert(&self.converter, self.display.back_buffer()) {
            return Err(OutputError::Convert {
                device: self.display.describe(),
                source,
            });
        }
        self.display.present()?;
        Ok(())
    }

    /// Shows a black screen (at stop).
    pub fn clear(&mut self) -> Result<(), OutputError> {
        self.display.back_buffer().fill(0);
        self.display.present()?;
        Ok(())
    }

    pub fn describe(&self) -> String {
        self.display.describe()
    }

    pub fn layout(&self) -> FrameLayout {
        self.display.layout()
    }
}
