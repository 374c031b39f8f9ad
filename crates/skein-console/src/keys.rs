//! The console's keys, and the commands they send through the supervisors. Pure: a key and the
//! state in, commands out.

use skein_station::OperatorCommand;
use skein_supervisor::{Reason, Request};

use crate::model::{Confirm, ConsoleState};

/// A key press, as the console reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// A character.
    Char(char),
    /// Arrow up.
    Up,
    /// Arrow down.
    Down,
    /// Ctrl-C (raw mode turns it into a key, not a signal).
    Interrupt,
    /// Escape.
    Escape,
}

/// What each key does, as the console shows it.
pub const HELP: &str = "l land all · E emergency stop all · ↑↓ select · L land it · S stop it · h hold it · r resume it · q quit (land all)";

fn command(drone: Option<usize>, request: Request) -> OperatorCommand {
    OperatorCommand { drone, request, reason: Reason::Operator }
}

/// Apply `key` to `state`; returns the commands to send.
pub fn handle(state: &mut ConsoleState, key: Key) -> Vec<OperatorCommand> {
    let n = state.rows.len();
    if let Some(ask) = state.confirm.take() {
        // Only `y` confirms; any other key cancels (Ctrl-C still goes through below).
        if key == Key::Char('y') {
            return match ask {
                Confirm::StopAll => vec![command(None, Request::EmergencyStop)],
                Confirm::Stop(i) => vec![command(Some(i), Request::EmergencyStop)],
            };
        }
        if key != Key::Interrupt {
            return Vec::new();
        }
    }
    let me = state.selected.min(n.saturating_sub(1));
    match key {
        Key::Interrupt => {
            state.interrupts += 1;
            let request = if state.interrupts == 1 { Request::Land } else { Request::EmergencyStop };
            vec![OperatorCommand { drone: None, request, reason: Reason::Shutdown }]
        }
        Key::Char('l') => vec![command(None, Request::Land)],
        Key::Char('q') => {
            state.quitting = true;
            vec![command(None, Request::Land)]
        }
        Key::Char('E') => {
            state.confirm = Some(Confirm::StopAll);
            Vec::new()
        }
        Key::Char('S') if n > 0 => {
            state.confirm = Some(Confirm::Stop(me));
            Vec::new()
        }
        Key::Char('L') if n > 0 => vec![command(Some(me), Request::Land)],
        Key::Char('h') if n > 0 => vec![command(Some(me), Request::Hold)],
        Key::Char('r') if n > 0 => vec![command(Some(me), Request::Resume)],
        Key::Up | Key::Char('k') => {
            state.selected = me.saturating_sub(1);
            Vec::new()
        }
        Key::Down | Key::Char('j') => {
            state.selected = (me + 1).min(n.saturating_sub(1));
            Vec::new()
        }
        Key::Char(c @ '1'..='9') => {
            let i = c as usize - '1' as usize;
            if i < n {
                state.selected = i;
            }
            Vec::new()
        }
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> ConsoleState {
        let names: Vec<String> = ["cf1", "cf2", "cf3"].iter().map(|s| s.to_string()).collect();
        ConsoleState::new("t", &names, 0.2, 1.0)
    }

    fn one(c: Vec<OperatorCommand>) -> (Option<usize>, Request, Reason) {
        assert_eq!(c.len(), 1, "{c:?}");
        (c[0].drone, c[0].request, c[0].reason)
    }

    #[test]
    fn keys_send_commands_through_the_supervisors() {
        let mut s = state();
        assert_eq!(one(handle(&mut s, Key::Char('l'))), (None, Request::Land, Reason::Operator));
        handle(&mut s, Key::Down);
        handle(&mut s, Key::Down);
        handle(&mut s, Key::Down);
        assert_eq!(s.selected, 2, "stops at the last drone");
        assert_eq!(one(handle(&mut s, Key::Char('L'))), (Some(2), Request::Land, Reason::Operator));
        handle(&mut s, Key::Char('1'));
        assert_eq!(one(handle(&mut s, Key::Char('h'))), (Some(0), Request::Hold, Reason::Operator));
        assert_eq!(one(handle(&mut s, Key::Char('r'))), (Some(0), Request::Resume, Reason::Operator));
        handle(&mut s, Key::Char('9'));
        assert_eq!(s.selected, 0, "no ninth drone");
    }

    #[test]
    fn emergency_stops_need_a_confirmation() {
        let mut s = state();
        assert!(handle(&mut s, Key::Char('E')).is_empty());
        assert_eq!(s.confirm, Some(Confirm::StopAll));
        assert!(handle(&mut s, Key::Char('n')).is_empty(), "any other key cancels");
        assert_eq!(s.confirm, None);
        handle(&mut s, Key::Char('E'));
        assert_eq!(one(handle(&mut s, Key::Char('y'))), (None, Request::EmergencyStop, Reason::Operator));
        handle(&mut s, Key::Char('2'));
        handle(&mut s, Key::Char('S'));
        assert_eq!(one(handle(&mut s, Key::Char('y'))), (Some(1), Request::EmergencyStop, Reason::Operator));
    }

    #[test]
    fn ctrl_c_lands_then_stops_and_quit_lands() {
        let mut s = state();
        handle(&mut s, Key::Char('E'));
        assert_eq!(one(handle(&mut s, Key::Interrupt)), (None, Request::Land, Reason::Shutdown));
        assert_eq!(one(handle(&mut s, Key::Interrupt)), (None, Request::EmergencyStop, Reason::Shutdown));
        let mut s = state();
        assert_eq!(one(handle(&mut s, Key::Char('q'))), (None, Request::Land, Reason::Operator));
        assert!(s.quitting);
    }
}
