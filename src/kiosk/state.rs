//! The kiosk's states and what each shows.
//!
//! * `Attract`: nobody engaged: the live mirror, an invitation, the garment's name.
//! * `Fitting`: a shopper wears the garment.
//! * `Lost`: the shopper vanished: the last garment image holds for
//!   `lost_hold_ms`, then fades out over `lost_fade_ms`, then `Attract`.
//! * `Fault`: a sensor or the garments are unusable: the "please call staff"
//!   screen while devices are reopened.
//!
//! Pure logic, no I/O, no allocation: the pipeline feeds it what it saw and
//! asks it how opaque the garment should be.

use std::time::Duration;

/// The kiosk state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Attract,
    Fitting,
    Lost,
    Fault,
}

impl State {
    pub const fn name(self) -> &'static str {
        match self {
            State::Attract => "attract",
            State::Fitting => "fitting",
            State::Lost => "lost",
            State::Fault => "fault",
        }
    }
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the pipeline saw this frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Observation {
    /// An engaged shopper is visible.
    pub shopper: bool,
    /// The engaged shopper is briefly missing (not lost yet).
    pub shopper_missing: bool,
    /// Camera and skeleton source deliver.
    pub sensors_ok: bool,
    /// At least one garment is usable.
    pub garments_ok: bool,
}

/// The state machine.
#[derive(Clone, Debug)]
pub struct StateMachine {
    state: State,
    entered_ms: f64,
    lost_hold_ms: f64,
    lost_fade_ms: f64,
}

impl StateMachine {
    pub fn new(lost_hold: Duration, lost_fade: Duration, now_ms: f64) -> Self {
        StateMachine {
            state: State::Attract,
            entered_ms: now_ms,
            lost_hold_ms: lost_hold.as_millis() as f64,
            lost_fade_ms: lost_fade.as_millis() as f64,
        }
    }

    pub fn set_timing(&mut self, lost_hold_ms: u32, lost_fade_ms: u32) {
        self.lost_hold_ms = lost_hold_ms as f64;
        self.lost_fade_ms = lost_fade_ms as f64;
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// Milliseconds since the current state was entered.
    pub fn age_ms(&self, now_ms: f64) -> f64 {
        now_ms - self.entered_ms
    }

    /// Advances on one observation; returns `(old, new)` when the state changed.
    pub fn update(&mut self, o: Observation, now_ms: f64) -> Option<(State, State)> {
        let next = if !o.sensors_ok || !o.garments_ok {
            State::Fault
        } else if o.shopper {
            State::Fitting
        } else {
            match self.state {
                State::Fitting if o.shopper_missing => State::Fitting,
                State::Fitting => State::Lost,
                State::Lost if self.age_ms(now_ms) >= self.lost_hold_ms + self.lost_fade_ms => {
                    State::Attract
                }
                State::Lost => State::Lost,
                State::Fault | State::Attract => State::Attract,
            }
        };
        if next != self.state {
            let old = self.state;
            self.state = next;
            self.entered_ms = now_ms;
            Some((old, next))
        } else {
            None
        }
    }

    /// Opacity of the garment layer (0..=1) in the current state.
    pub fn garment_opacity(&self, now_ms: f64) -> f32 {
        match self.state {
            State::Fitting => 1.0,
            State::Lost => {
                let t = self.age_ms(now_ms) - self.lost_hold_ms;
                if t <= 0.0 {
                    1.0
                } else if self.lost_fade_ms <= 0.0 {
                    0.0
                } else {
                    (1.0 - t / self.lost_fade_ms).clamp(0.0, 1.0) as f32
                }
            }
            State::Attract | State::Fault => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: Observation = Observation {
        shopper: false,
        shopper_missing: false,
        sensors_ok: true,
        garments_ok: true,
    };

    #[test]
    fn fitting_lost_fade_attract() {
        let mut m = StateMachine::new(Duration::from_millis(1000), Duration::from_millis(500), 0.0);
        assert_eq!(
            m.update(
                Observation {
                    shopper: true,
                    ..OK
                },
                10.0
            ),
            Some((State::Attract, State::Fitting))
        );
        assert_eq!(
            m.update(
                Observation {
                    shopper_missing: true,
                    ..OK
                },
                20.0
            ),
            None
        );
        assert_eq!(m.update(OK, 30.0), Some((State::Fitting, State::Lost)));
        assert_eq!(m.garment_opacity(500.0), 1.0);
        assert!((m.garment_opacity(1280.0) - 0.5).abs() < 1e-3);
        assert_eq!(m.update(OK, 1000.0), None);
        assert_eq!(m.update(OK, 1530.0), Some((State::Lost, State::Attract)));
        assert_eq!(m.garment_opacity(1600.0), 0.0);
    }

    #[test]
    fn fault_wins_and_clears() {
        let mut m = StateMachine::new(Duration::from_millis(1000), Duration::from_millis(500), 0.0);
        m.update(
            Observation {
                shopper: true,
                ..OK
            },
            0.0,
        );
        assert_eq!(
            m.update(
                Observation {
                    shopper: true,
                    sensors_ok: false,
                    ..OK
                },
                5.0
            ),
            Some((State::Fitting, State::Fault))
        );
        assert_eq!(m.garment_opacity(6.0), 0.0);
        assert_eq!(m.update(OK, 10.0), Some((State::Fault, State::Attract)));
        assert_eq!(
            m.update(
                Observation {
                    garments_ok: false,
                    ..OK
                },
                11.0
            ),
            Some((State::Attract, State::Fault))
        );
    }
}
