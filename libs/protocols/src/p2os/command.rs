//! P2OS client commands: a command number and at most one argument.

use super::{P2osError, encode_packet};

/// Argument type bytes.
const ARG_INT: u8 = 0x3B;
const ARG_NEG_INT: u8 = 0x1B;
const ARG_STR: u8 = 0x2B;

/// Command numbers of the ARCOS client command set used here.
pub mod command_number {
    /// `SYNC0` before the connection is open, `PULSE` (keep-alive) after.
    pub const SYNC0_PULSE: u8 = 0;
    /// `SYNC1` before the connection is open, `OPEN` after `SYNC2`.
    pub const SYNC1_OPEN: u8 = 1;
    /// `SYNC2` before the connection is open, `CLOSE` after.
    pub const SYNC2_CLOSE: u8 = 2;
    pub const ENABLE: u8 = 4;
    pub const SETA: u8 = 5;
    pub const SETV: u8 = 6;
    pub const SETO: u8 = 7;
    pub const SETRV: u8 = 10;
    pub const VEL: u8 = 11;
    pub const HEAD: u8 = 12;
    pub const DHEAD: u8 = 13;
    pub const RVEL: u8 = 21;
    pub const SONAR: u8 = 28;
    pub const STOP: u8 = 29;
    pub const VEL2: u8 = 32;
    pub const E_STOP: u8 = 55;
}
use command_number as n;

/// A command argument. Integers travel as a type byte (positive or negative) and a 16-bit
/// magnitude, low byte first; strings as a length byte and the characters.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Argument {
    None,
    /// -65535 ..= 65535.
    Int(i32),
    Str(Vec<u8>),
}

impl Argument {
    fn encode_into(&self, out: &mut Vec<u8>) -> Result<(), P2osError> {
        match self {
            Argument::None => {}
            Argument::Int(v) => {
                let magnitude = u16::try_from(v.unsigned_abs())
                    .map_err(|_| P2osError::IntegerOutOfRange(*v))?;
                out.push(if *v < 0 { ARG_NEG_INT } else { ARG_INT });
                out.extend_from_slice(&magnitude.to_le_bytes());
            }
            Argument::Str(s) => {
                let len = u8::try_from(s.len()).map_err(|_| P2osError::TooLong(s.len()))?;
                out.push(ARG_STR);
                out.push(len);
                out.extend_from_slice(s);
            }
        }
        Ok(())
    }

    fn decode(bytes: &[u8]) -> Result<Argument, P2osError> {
        match bytes {
            [] => Ok(Argument::None),
            [ARG_INT, lo, hi] => Ok(Argument::Int(i32::from(u16::from_le_bytes([*lo, *hi])))),
            [ARG_NEG_INT, lo, hi] => Ok(Argument::Int(-i32::from(u16::from_le_bytes([*lo, *hi])))),
            [ARG_STR, len, rest @ ..] if usize::from(*len) == rest.len() => {
                Ok(Argument::Str(rest.to_vec()))
            }
            [ARG_INT | ARG_NEG_INT | ARG_STR, ..] => Err(P2osError::BadArgumentLength),
            [other, ..] => Err(P2osError::BadArgumentType(*other)),
        }
    }
}

/// A client command. Numbers 0, 1 and 2 mean `SYNC0/1/2` during the handshake and
/// `PULSE`/`OPEN`/`CLOSE` afterwards; the bytes are identical, so [`Command::decode`] returns
/// the `Sync*` variants and the device state machine calls [`Command::as_connected`] once the
/// handshake is done.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Command {
    Sync0,
    Sync1,
    Sync2,
    /// Keep-alive: the server stops the motors if no command arrives for the watchdog time.
    Pulse,
    /// Start the server (SIPs begin).
    Open,
    /// Stop the server and return to the handshake state.
    Close,
    /// Motors on/off.
    Enable(bool),
    /// `SETA`: translational acceleration (positive) or deceleration (negative), mm/s^2.
    SetAccel(i16),
    /// `SETV`: maximum translational velocity, mm/s.
    SetMaxVel(u16),
    /// `SETO`: reset the odometry origin to (0, 0, 0).
    SetOdometry,
    /// `SETRV`: maximum rotational velocity, deg/s.
    SetMaxRotVel(u16),
    /// `VEL`: translational velocity, mm/s (negative backwards).
    Vel(i16),
    /// `HEAD`: absolute heading, degrees.
    Head(i16),
    /// `DHEAD`: heading change, degrees.
    DeltaHead(i16),
    /// `RVEL`: rotational velocity, deg/s (positive counter-clockwise).
    RotVel(i16),
    /// `SONAR`: all sonar arrays on/off.
    Sonar(bool),
    /// `STOP`: decelerate to a stop, motors stay enabled.
    Stop,
    /// `VEL2`: independent wheel velocities in the robot's `Vel2Divisor` units (20 mm/s on
    /// Pioneer 2/3). Sent as one 16-bit word, left wheel in the high byte, right in the low.
    Vel2 {
        left: i8,
        right: i8,
    },
    /// `E_STOP`: stop at maximum deceleration.
    EStop,
    /// Any other command, kept raw.
    Other {
        number: u8,
        argument: Argument,
    },
}

impl Command {
    pub fn number(&self) -> u8 {
        match self {
            Command::Sync0 | Command::Pulse => n::SYNC0_PULSE,
            Command::Sync1 | Command::Open => n::SYNC1_OPEN,
            Command::Sync2 | Command::Close => n::SYNC2_CLOSE,
            Command::Enable(_) => n::ENABLE,
            Command::SetAccel(_) => n::SETA,
            Command::SetMaxVel(_) => n::SETV,
            Command::SetOdometry => n::SETO,
            Command::SetMaxRotVel(_) => n::SETRV,
            Command::Vel(_) => n::VEL,
            Command::Head(_) => n::HEAD,
            Command::DeltaHead(_) => n::DHEAD,
            Command::RotVel(_) => n::RVEL,
            Command::Sonar(_) => n::SONAR,
            Command::Stop => n::STOP,
            Command::Vel2 { .. } => n::VEL2,
            Command::EStop => n::E_STOP,
            Command::Other { number, .. } => *number,
        }
    }

    pub fn argument(&self) -> Argument {
        match self {
            Command::Enable(on) | Command::Sonar(on) => Argument::Int(i32::from(*on)),
            Command::SetAccel(v)
            | Command::Vel(v)
            | Command::Head(v)
            | Command::DeltaHead(v)
            | Command::RotVel(v) => Argument::Int(i32::from(*v)),
            Command::SetMaxVel(v) | Command::SetMaxRotVel(v) => Argument::Int(i32::from(*v)),
            Command::Vel2 { left, right } => {
                // As ARIA sends it: the raw word as a positive integer.
                Argument::Int(i32::from(u16::from_le_bytes([*right as u8, *left as u8])))
            }
            Command::Other { argument, .. } => argument.clone(),
            _ => Argument::None,
        }
    }

    /// The command's packet bytes.
    pub fn encode(&self) -> Result<Vec<u8>, P2osError> {
        let mut data = vec![self.number()];
        self.argument().encode_into(&mut data)?;
        encode_packet(&data)
    }

    /// Parses a command packet's data (as returned by the packet decoder). Commands that take
    /// no argument ignore one if present, as ARCOS does.
    pub fn decode(data: &[u8]) -> Result<Command, P2osError> {
        let (&number, rest) = data.split_first().ok_or(P2osError::Empty)?;
        let argument = Argument::decode(rest)?;
        let int = || match argument {
            Argument::Int(v) => Ok(v),
            _ => Err(P2osError::MissingArgument { command: number }),
        };
        let out_of_range = |value| P2osError::ArgumentOutOfRange {
            command: number,
            value,
        };
        let signed = || int().and_then(|v| i16::try_from(v).map_err(|_| out_of_range(v)));
        let unsigned = || int().and_then(|v| u16::try_from(v).map_err(|_| out_of_range(v)));
        let flag = || match int()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(out_of_range(v)),
        };
        Ok(match number {
            n::SYNC0_PULSE => Command::Sync0,
            n::SYNC1_OPEN => Command::Sync1,
            n::SYNC2_CLOSE => Command::Sync2,
            n::ENABLE => Command::Enable(flag()?),
            n::SETA => Command::SetAccel(signed()?),
            n::SETV => Command::SetMaxVel(unsigned()?),
            n::SETO => Command::SetOdometry,
            n::SETRV => Command::SetMaxRotVel(unsigned()?),
            n::VEL => Command::Vel(signed()?),
            n::HEAD => Command::Head(signed()?),
            n::DHEAD => Command::DeltaHead(signed()?),
            n::RVEL => Command::RotVel(signed()?),
            n::SONAR => Command::Sonar(flag()?),
            n::STOP => Command::Stop,
            n::VEL2 => {
                // Two's complement of the signed value, so a negative-typed word decodes the
                // same bytes as ARCOS sees them.
                let [right, left] = ((int()? & 0xFFFF) as u16).to_le_bytes();
                Command::Vel2 {
                    left: left as i8,
                    right: right as i8,
                }
            }
            n::E_STOP => Command::EStop,
            _ => Command::Other { number, argument },
        })
    }

    /// After the handshake, 0/1/2 are `PULSE`/`OPEN`/`CLOSE`.
    pub fn as_connected(self) -> Command {
        match self {
            Command::Sync0 => Command::Pulse,
            Command::Sync1 => Command::Open,
            Command::Sync2 => Command::Close,
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_vectors() {
        assert_eq!(
            Command::Sync0.encode().unwrap(),
            [0xFA, 0xFB, 0x03, 0x00, 0x00, 0x00]
        );
        assert_eq!(
            Command::Enable(true).encode().unwrap(),
            [0xFA, 0xFB, 0x06, 0x04, 0x3B, 0x01, 0x00, 0x05, 0x3B]
        );
        assert_eq!(
            Command::Vel(300).encode().unwrap(),
            [0xFA, 0xFB, 0x06, 0x0B, 0x3B, 0x2C, 0x01, 0x37, 0x3C]
        );
    }

    #[test]
    fn hand_computed_vectors() {
        // SYNC1: data 01 -> odd byte XORed into the low byte: 0x0001.
        assert_eq!(
            Command::Sync1.encode().unwrap(),
            [0xFA, 0xFB, 0x03, 0x01, 0x00, 0x01]
        );
        assert_eq!(
            Command::Sync2.encode().unwrap(),
            [0xFA, 0xFB, 0x03, 0x02, 0x00, 0x02]
        );
        // RVEL -10: 15 1B 0A 00 -> 0x151B + 0x0A00 = 0x1F1B.
        assert_eq!(
            Command::RotVel(-10).encode().unwrap(),
            [0xFA, 0xFB, 0x06, 0x15, 0x1B, 0x0A, 0x00, 0x1F, 0x1B]
        );
        // VEL2 left 5, right -3: word 0x05FD sent as positive int FD 05.
        // 0x203B + 0xFD05 = 0x11D40 -> 0x1D40.
        assert_eq!(
            Command::Vel2 { left: 5, right: -3 }.encode().unwrap(),
            [0xFA, 0xFB, 0x06, 0x20, 0x3B, 0xFD, 0x05, 0x1D, 0x40]
        );
        // E_STOP: 0x37 alone -> 0x0037.
        assert_eq!(
            Command::EStop.encode().unwrap(),
            [0xFA, 0xFB, 0x03, 0x37, 0x00, 0x37]
        );
    }

    #[test]
    fn decode_inverts_encode() {
        for cmd in [
            Command::Enable(false),
            Command::Vel(-32768),
            Command::Vel(32767),
            Command::RotVel(45),
            Command::Head(90),
            Command::DeltaHead(-90),
            Command::SetAccel(-300),
            Command::SetMaxVel(1000),
            Command::SetMaxRotVel(100),
            Command::SetOdometry,
            Command::Sonar(true),
            Command::Stop,
            Command::EStop,
            Command::Vel2 {
                left: -128,
                right: 127,
            },
            Command::Vel2 {
                left: -1,
                right: -1,
            },
            Command::Other {
                number: 15,
                argument: Argument::Str(b"hi".to_vec()),
            },
            Command::Other {
                number: 30,
                argument: Argument::Int(-65535),
            },
        ] {
            let bytes = cmd.encode().unwrap();
            let data = &bytes[3..bytes.len() - 2];
            assert_eq!(Command::decode(data), Ok(cmd));
        }
    }

    #[test]
    fn sync_numbers_become_pulse_open_close_when_connected() {
        assert_eq!(
            Command::decode(&[0]).map(Command::as_connected),
            Ok(Command::Pulse)
        );
        assert_eq!(
            Command::decode(&[1]).map(Command::as_connected),
            Ok(Command::Open)
        );
        assert_eq!(
            Command::decode(&[2]).map(Command::as_connected),
            Ok(Command::Close)
        );
        assert_eq!(Command::Pulse.encode(), Command::Sync0.encode());
    }

    #[test]
    fn decode_rejects_bad_arguments() {
        assert_eq!(Command::decode(&[]), Err(P2osError::Empty));
        assert_eq!(
            Command::decode(&[11]),
            Err(P2osError::MissingArgument { command: 11 })
        );
        assert_eq!(
            Command::decode(&[11, 0x3B, 0x01]),
            Err(P2osError::BadArgumentLength)
        );
        assert_eq!(
            Command::decode(&[11, 0x4B, 0, 0]),
            Err(P2osError::BadArgumentType(0x4B))
        );
        assert_eq!(
            Command::decode(&[11, 0x3B, 0xFF, 0xFF]),
            Err(P2osError::ArgumentOutOfRange {
                command: 11,
                value: 65535
            })
        );
        assert_eq!(
            Command::decode(&[4, 0x3B, 2, 0]),
            Err(P2osError::ArgumentOutOfRange {
                command: 4,
                value: 2
            })
        );
        assert_eq!(
            Command::decode(&[15, 0x2B, 3, b'a']),
            Err(P2osError::BadArgumentLength)
        );
        assert_eq!(
            Command::Other {
                number: 30,
                argument: Argument::Int(70000)
            }
            .encode(),
            Err(P2osError::IntegerOutOfRange(70000))
        );
    }
}
