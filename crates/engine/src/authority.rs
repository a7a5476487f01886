//! Who may command the daemon: the configured ground-station ids, and a signature when a key is set.
//!
//! Every COMMAND_LONG / COMMAND_INT addressed to us passes [`CommandPolicy::check`] before the
//! engine acts on it; a refusal is answered MAV_RESULT_DENIED and reported. The default senders
//! are the ground stations' conventional ids: system 255 with component 190
//! (MAV_COMP_ID_MISSIONPLANNER: Mission Planner, QGroundControl) or 0 (MAVProxy, pymavlink).

use crate::event::CommandRefusal;
use crate::types::CommandIn;

/// One allowed sender: a system id and a component id (None = any component of that system).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandSender {
    /// System id.
    pub system_id: u8,
    /// Component id, or None for any.
    pub component_id: Option<u8>,
}

impl CommandSender {
    /// `"SYS:COMP"`, with `*` for any component (e.g. `"255:190"`, `"255:*"`).
    pub fn parse(s: &str) -> Result<Self, String> {
        let (sys, comp) = s
            .split_once(':')
            .ok_or_else(|| format!("`{s}` is not SYSID:COMPID (e.g. 255:190, or 255:* for any)"))?;
        let system_id = sys
            .trim()
            .parse::<u8>()
            .map_err(|_| format!("`{s}`: system id `{sys}` is not 0–255"))?;
        let comp = comp.trim();
        let component_id = if comp == "*" {
            None
        } else {
            Some(
                comp.parse::<u8>()
                    .map_err(|_| format!("`{s}`: component id `{comp}` is not 0–255 or *"))?,
            )
        };
        Ok(Self {
            system_id,
            component_id,
        })
    }

    fn allows(&self, system_id: u8, component_id: u8) -> bool {
        self.system_id == system_id && self.component_id.is_none_or(|c| c == component_id)
    }
}

/// Who may command the daemon.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommandPolicy {
    /// The senders whose commands are acted on.
    pub senders: Vec<CommandSender>,
    /// Commands must carry a valid signature (true whenever a signing key is loaded).
    pub require_signature: bool,
}

/// The default senders: 255:190 (Mission Planner, QGroundControl) and 255:0 (MAVProxy).
pub const DEFAULT_COMMAND_SENDERS: [CommandSender; 2] = [
    CommandSender {
        system_id: 255,
        component_id: Some(190),
    },
    CommandSender {
        system_id: 255,
        component_id: Some(0),
    },
];

impl std::fmt::Display for CommandSender {
    /// As `[mavlink] command_senders` writes it (what [`CommandSender::parse`] reads).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.component_id {
            Some(c) => write!(f, "{}:{c}", self.system_id),
            None => write!(f, "{}:*", self.system_id),
        }
    }
}

impl Default for CommandPolicy {
    fn default() -> Self {
        Self {
            senders: DEFAULT_COMMAND_SENDERS.to_vec(),
            require_signature: false,
        }
    }
}

impl CommandPolicy {
    /// Ok when `c` may be acted on; otherwise why not.
    pub fn check(&self, c: &CommandIn) -> Result<(), CommandRefusal> {
        self.check_sender(c.from_system, c.from_component, c.signed)
    }

    /// The same for any write from `system_id`/`component_id` (commands, PARAM_SET).
    pub fn check_sender(
        &self,
        system_id: u8,
        component_id: u8,
        signed: bool,
    ) -> Result<(), CommandRefusal> {
        if !self
            .senders
            .iter()
            .any(|s| s.allows(system_id, component_id))
        {
            return Err(CommandRefusal::UnknownSender);
        }
        if self.require_signature && !signed {
            return Err(CommandRefusal::Unsigned);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(sys: u8, comp: u8, signed: bool) -> CommandIn {
        CommandIn {
            from_system: sys,
            from_component: comp,
            command: 31010,
            params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            signed,
        }
    }

    #[test]
    fn only_configured_senders_and_with_a_key_only_signed_commands() {
        let p = CommandPolicy::default();
        assert_eq!(p.check(&cmd(255, 190, false)), Ok(()));
        assert_eq!(p.check(&cmd(255, 0, false)), Ok(()));
        assert_eq!(
            p.check(&cmd(42, 42, false)),
            Err(CommandRefusal::UnknownSender)
        );
        assert_eq!(
            p.check(&cmd(255, 1, false)),
            Err(CommandRefusal::UnknownSender)
        );
        let signed = CommandPolicy {
            require_signature: true,
            ..CommandPolicy::default()
        };
        assert_eq!(
            signed.check(&cmd(255, 190, false)),
            Err(CommandRefusal::Unsigned)
        );
        assert_eq!(signed.check(&cmd(255, 190, true)), Ok(()));
        // a signature does not make a stranger a ground station
        assert_eq!(
            signed.check(&cmd(42, 42, true)),
            Err(CommandRefusal::UnknownSender)
        );
    }

    #[test]
    fn senders_print_as_they_parse() {
        for s in ["255:190", "255:0", "7:*"] {
            assert_eq!(CommandSender::parse(s).unwrap().to_string(), s);
        }
    }

    #[test]
    fn senders_parse_with_a_wildcard_component() {
        let any = CommandSender::parse(" 7 : * ").unwrap();
        assert!(any.allows(7, 3) && !any.allows(8, 3));
        assert_eq!(
            CommandSender::parse("255:190").unwrap(),
            CommandSender {
                system_id: 255,
                component_id: Some(190)
            }
        );
        for bad in ["255", "256:1", "1:x", ":1", "1:"] {
            assert!(CommandSender::parse(bad).is_err(), "{bad}");
        }
    }
}
