//! Roles and tokens: who may see and who may drive.
//!
//! Three roles, each with its own token, generated at start-up (or given in config) and
//! printed as ready-to-open URLs whose path names the role. The WebSocket checks the token;
//! each command is checked against the role before it reaches Zenoh.

use std::fmt;

use conav_protocol::Topic;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// May drive, set goals and modes, and engage the e-stop.
    Rider,
    /// Sees everything, may engage the e-stop and say who rides, may not drive.
    Caregiver,
    /// Sees.
    Viewer,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Rider, Role::Caregiver, Role::Viewer];

    pub fn name(self) -> &'static str {
        match self {
            Role::Rider => "rider",
            Role::Caregiver => "caregiver",
            Role::Viewer => "viewer",
        }
    }

    pub fn from_name(name: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == name)
    }

    /// May this role send a command on `topic`?
    pub fn may_send(self, topic: &Topic) -> bool {
        match self {
            // A rider drives; who rides (and their learned blend) is a caregiver's to set.
            Role::Rider => topic.is_command() && *topic != Topic::Rider,
            // A caregiver may stop the chair, say where it is and who rides, never drive it.
            Role::Caregiver => matches!(topic, Topic::Estop | Topic::InitialPose | Topic::Rider),
            Role::Viewer => false,
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One token per role.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tokens {
    pub rider: String,
    pub caregiver: String,
    pub viewer: String,
}

impl Tokens {
    /// Fresh random tokens (128 bits each, from the operating system).
    pub fn generate() -> std::io::Result<Self> {
        let fresh = || -> std::io::Result<String> {
            use std::io::Read;
            let mut bytes = [0u8; 16];
            std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
            Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
        };
        Ok(Self {
            rider: fresh()?,
            caregiver: fresh()?,
            viewer: fresh()?,
        })
    }

    /// Fresh tokens, except where `given(role)` names one (from configuration, e.g. the
    /// `CONAV_RIDER_TOKEN` environment variable). A given token must be 16–128 characters
    /// of `A-Z a-z 0-9 _ -`, so it is hard to guess and safe in a URL.
    pub fn generate_or(given: impl Fn(Role) -> Option<String>) -> Result<Self, String> {
        let mut t = Self::generate().map_err(|e| format!("cannot make tokens: {e}"))?;
        for role in Role::ALL {
            let Some(v) = given(role) else { continue };
            let ok = (16..=128).contains(&v.len())
                && v.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !ok {
                return Err(format!(
                    "the {role} token must be 16-128 characters of A-Z, a-z, 0-9, '_' or '-'"
                ));
            }
            match role {
                Role::Rider => t.rider = v,
                Role::Caregiver => t.caregiver = v,
                Role::Viewer => t.viewer = v,
            }
        }
        if t.rider == t.caregiver || t.rider == t.viewer || t.caregiver == t.viewer {
            return Err("each role needs its own token".into());
        }
        Ok(t)
    }

    pub fn token(&self, role: Role) -> &str {
        match role {
            Role::Rider => &self.rider,
            Role::Caregiver => &self.caregiver,
            Role::Viewer => &self.viewer,
        }
    }

    /// The role a token grants, comparing in constant time.
    pub fn role_of(&self, token: &str) -> Option<Role> {
        let same = |a: &str, b: &str| {
            a.len() == b.len()
                && a.bytes()
                    .zip(b.bytes())
                    .fold(0u8, |acc, (x, y)| acc | (x ^ y))
                    == 0
        };
        Role::ALL.into_iter().find(|r| same(self.token(*r), token))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_and_tokens() {
        let t = Tokens::generate().unwrap();
        assert_eq!(t.rider.len(), 32);
        assert_ne!(t.rider, t.caregiver);
        assert_eq!(t.role_of(&t.caregiver), Some(Role::Caregiver));
        assert_eq!(t.role_of("nope"), None);
        assert!(Role::Rider.may_send(&Topic::Joy));
        assert!(!Role::Caregiver.may_send(&Topic::Joy) && Role::Caregiver.may_send(&Topic::Estop));
        assert!(!Role::Viewer.may_send(&Topic::Estop));
        assert!(!Role::Rider.may_send(&Topic::Odom));
        assert!(Role::Caregiver.may_send(&Topic::Rider) && !Role::Rider.may_send(&Topic::Rider));
        assert!(!Role::Viewer.may_send(&Topic::Rider));
        let set = Tokens::generate_or(|r| {
            (r == Role::Caregiver).then(|| "care-token-0123456789".to_string())
        })
        .unwrap();
        assert_eq!(set.role_of("care-token-0123456789"), Some(Role::Caregiver));
        assert!(Tokens::generate_or(|_| Some("short".into())).is_err());
        assert!(Tokens::generate_or(|_| Some("same-token-for-everyone".into())).is_err());
    }
}
