//! The text each kiosk state puts on the screen: the attract line and the
//! garment's name, the fault screens, the name while fitting.

use super::pipeline::LoadedGarment;
use crate::config::Config;
use crate::imaging::RgbaImage;
use crate::imaging::text::{Anchor, KioskScreen, TextPainter, TextStyle};
use crate::kiosk::state::State;

/// The display name of garment `i` ("" when there is none).
pub(super) fn garment_name(garments: &[LoadedGarment], i: usize) -> &str {
    garments
        .get(i)
        .map(|g| g.display_name.as_str())
        .unwrap_or("")
}

/// Draws the text of `state` onto `img` (camera size); returns the screen
/// box of the text while fitting or lost (the steady state's one block),
/// an empty box otherwise.
pub(super) fn draw_state_text(
    painter: &TextPainter,
    img: &mut RgbaImage,
    state: State,
    name: &str,
    no_garments: bool,
    cfg: &Config,
) -> [u32; 4] {
    let (w, h) = (img.width, img.height);
    let area = [0, 0, w, h];
    let small = TextStyle {
        scale: (h / 240).max(1),
        ..TextStyle::default()
    };
    let big = TextStyle {
        scale: (h / 160).max(2),
        ..TextStyle::default()
    };
    match state {
        State::Fault => {
            // No garment is open, or a sensor is gone.
            if no_garments {
                painter.draw_screen(
                    img,
                    KioskScreen::Error("No garment database could be opened."),
                    area,
                );
            } else {
                painter.draw_screen(img, KioskScreen::CallStaff, area);
            }
            [0; 4]
        }
        State::Attract => {
            let margin = h / 12;
            painter.draw_in(
                img,
                &cfg.kiosk.attract_text,
                [0, margin, w, h],
                Anchor::TopCenter,
                &big,
            );
            if !name.is_empty() {
                painter.draw_in(
                    img,
                    name,
                    [0, 0, w, h - margin],
                    Anchor::BottomCenter,
                    &small,
                );
            }
            [0; 4]
        }
        State::Fitting | State::Lost => {
            if name.is_empty() {
                [0; 4]
            } else {
                painter.draw_in(
                    img,
                    name,
                    [0, 0, w, h - h / 24],
                    Anchor::BottomCenter,
                    &small,
                )
            }
        }
    }
}
