//! Where rmw_zenoh (Jazzy 0.2.4 and later, Kilted 0.6) puts a topic on Zenoh and how it
//! tells the ROS 2 graph about it (its docs/design.md and liveliness code):
//!
//! ```text
//! data      <domain>/<topic without its leading '/'>/<pkg::msg::dds_::Name_>/<RIHS01_hash>
//! node      @ros2_lv/<domain>/<zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>
//! endpoint  @ros2_lv/<domain>/<zid>/<node id>/<entity id>/MP|MS/<enclave>/<namespace>/<node>
//!               /<topic>/<type>/<hash>/<qos>
//! qos       <reliability>:<durability>:<history>,<depth>:<deadline>:<lifespan>:<liveliness>
//!               (a field equal to rmw_zenoh's default is left empty)
//! attachment  i64 sequence number (from 1), i64 source time (ns since the Unix epoch),
//!             0x10 and the 16-byte publisher GID (zenoh-ext's encoding of [u8; 16])
//! ```
//!
//! In a token every `/` of a name becomes `%`, and an empty namespace or enclave is `%`.

use super::msgs::RosType;
use crate::DecodeError;

/// The QoS of one endpoint, as far as the chair uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliable: bool,
    /// TRANSIENT_LOCAL: a late subscriber gets the last `depth` samples.
    pub transient_local: bool,
    /// KEEP_LAST depth.
    pub depth: u32,
}

impl Qos {
    /// Reliable, volatile, keep last `depth` (ROS 2's default profile has depth 10).
    pub const fn reliable(depth: u32) -> Self {
        Self {
            reliable: true,
            transient_local: false,
            depth,
        }
    }

    /// Best effort, volatile (the sensor-data profile).
    pub const fn sensor(depth: u32) -> Self {
        Self {
            reliable: false,
            transient_local: false,
            depth,
        }
    }

    /// Reliable, transient local, keep last 1 (a map, static transforms).
    pub const fn latched() -> Self {
        Self {
            reliable: true,
            transient_local: true,
            depth: 1,
        }
    }

    /// The token's QoS part: reliability 2 (best effort) or default (reliable), durability
    /// 1 (transient local) or default (volatile), history keep-last (default) with its
    /// depth, and deadline, lifespan and liveliness at their defaults.
    pub fn token_part(&self) -> String {
        let reliability = if self.reliable { "" } else { "2" };
        let durability = if self.transient_local { "1" } else { "" };
        format!("{reliability}:{durability}:,{}:,:,:,,", self.depth)
    }
}

/// One ROS 2 topic as the chair offers or takes it.
#[derive(Debug, Clone, PartialEq)]
pub struct RosTopic {
    /// The fully qualified name, `/` first (`/odom`, `/chair1/odom`).
    pub name: String,
    pub ty: RosType,
    pub qos: Qos,
}

/// `name` under `namespace` (`""` or `/` for none): `/ns/name`.
pub fn qualified(namespace: &str, name: &str) -> String {
    let ns = namespace.trim_matches('/');
    let name = name.trim_start_matches('/');
    if ns.is_empty() {
        format!("/{name}")
    } else {
        format!("/{ns}/{name}")
    }
}

/// A namespace or topic name ROS 2 accepts: `/`-separated tokens of `[A-Za-z0-9_]` not
/// starting with a digit (what the chair's flags are checked against).
pub fn check_name(what: &str, name: &str) -> Result<(), String> {
    for token in name.trim_matches('/').split('/').filter(|t| !t.is_empty()) {
        let ok = token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !token.starts_with(|c: char| c.is_ascii_digit());
        if !ok {
            return Err(format!(
                "{what} `{name}`: `{token}` is not a ROS name (letters, digits and _, not \
                 starting with a digit)"
            ));
        }
    }
    if name.contains("//") {
        return Err(format!("{what} `{name}`: an empty name between two /"));
    }
    Ok(())
}

impl RosTopic {
    pub fn new(namespace: &str, name: &str, ty: RosType, qos: Qos) -> Self {
        Self {
            name: qualified(namespace, name),
            ty,
            qos,
        }
    }

    /// The data key expression.
    pub fn key(&self, domain: u32) -> String {
        format!(
            "{domain}/{}/{}/{}",
            self.name.trim_matches('/'),
            self.ty.dds_name(),
            self.ty.hash
        )
    }
}

/// `/` → `%` (rmw_zenoh's mangling of names inside a token).
fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The chair's ROS 2 node on one Zenoh session.
#[derive(Debug, Clone, PartialEq)]
pub struct RosNode {
    pub domain: u32,
    /// The Zenoh session's id as Zenoh prints it.
    pub zid: String,
    pub node_id: u32,
    /// `/` for none.
    pub namespace: String,
    pub name: String,
}

/// Publisher or subscription.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndpointKind {
    Publisher,
    Subscription,
}

impl RosNode {
    fn prefix(&self, entity_id: u32, kind: &str) -> String {
        let ns = if self.namespace.trim_matches('/').is_empty() {
            "%".to_string()
        } else {
            mangle(&format!("/{}", self.namespace.trim_matches('/')))
        };
        format!(
            "@ros2_lv/{}/{}/{}/{entity_id}/{kind}/%/{ns}/{}",
            self.domain,
            self.zid,
            self.node_id,
            mangle(&self.name)
        )
    }

    /// The node's liveliness token (`ros2 node list`).
    pub fn node_token(&self) -> String {
        self.prefix(self.node_id, "NN")
    }

    /// A publisher's or subscription's token (`ros2 topic list`, `ros2 topic info`).
    pub fn endpoint_token(&self, entity_id: u32, kind: EndpointKind, topic: &RosTopic) -> String {
        let kind = match kind {
            EndpointKind::Publisher => "MP",
            EndpointKind::Subscription => "MS",
        };
        format!(
            "{}/{}/{}/{}/{}",
            self.prefix(entity_id, kind),
            mangle(&topic.name),
            topic.ty.dds_name(),
            topic.ty.hash,
            topic.qos.token_part()
        )
    }
}

/// The key on which a transient-local topic's last samples are offered to late
/// subscribers, as zenoh-ext's advanced publisher without miss detection declares it (a
/// queryable and a liveliness token); replies go out on the data key itself.
pub fn cache_key(data_key: &str, zid: &str) -> String {
    format!("{data_key}/@adv/pub/{zid}/uhlc/_")
}

/// A publisher's GID: 16 bytes from its token (FNV-1a, two lanes). rmw_zenoh takes an
/// XXH3-128 of the token; subscribers only compare GIDs, so any stable unique value serves.
pub fn gid(token: &str) -> [u8; 16] {
    let lane = |seed: u64| {
        token.bytes().fold(seed, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    };
    let mut out = [0u8; 16];
    out[..8].copy_from_slice(&lane(0xcbf2_9ce4_8422_2325).to_le_bytes());
    out[8..].copy_from_slice(&lane(0x84222325_cbf29ce4).to_le_bytes());
    out
}

/// The attachment every rmw_zenoh sample carries (33 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    pub sequence: i64,
    /// ns since the Unix epoch.
    pub source_time_ns: i64,
    pub gid: [u8; 16],
}

pub const ATTACHMENT_BYTES: usize = 33;

impl Attachment {
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(ATTACHMENT_BYTES);
        out.extend_from_slice(&self.sequence.to_le_bytes());
        out.extend_from_slice(&self.source_time_ns.to_le_bytes());
        out.push(16);
        out.extend_from_slice(&self.gid);
        out
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let bad = |problem: String| DecodeError::Binary {
            schema: "rmw_zenoh attachment",
            field: "attachment".into(),
            problem,
        };
        if bytes.len() != ATTACHMENT_BYTES || bytes[16] != 16 {
            return Err(bad(format!(
                "{} bytes; rmw_zenoh's is {ATTACHMENT_BYTES} (two i64, then 0x10 and a 16-byte GID)",
                bytes.len()
            )));
        }
        let i64_at = |at: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[at..at + 8]);
            i64::from_le_bytes(b)
        };
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&bytes[17..]);
        Ok(Self {
            sequence: i64_at(0),
            source_time_ns: i64_at(8),
            gid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::msgs::{OCCUPANCY_GRID, TWIST};
    use super::*;

    /// The examples of rmw_zenoh's design document and liveliness code, rebuilt.
    #[test]
    fn keys_and_tokens_match_rmw_zenohs_examples() {
        let map = RosTopic::new("", "map", OCCUPANCY_GRID, Qos::latched());
        assert_eq!(
            map.key(0),
            format!(
                "0/map/nav_msgs::msg::dds_::OccupancyGrid_/{}",
                OCCUPANCY_GRID.hash
            )
        );
        let ns = RosTopic::new("/robot1", "cmd_vel", TWIST, Qos::reliable(10));
        assert_eq!(ns.name, "/robot1/cmd_vel");
        assert!(ns
            .key(2)
            .starts_with("2/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_"));
        assert_eq!(Qos::reliable(10).token_part(), "::,10:,:,:,,");
        assert_eq!(Qos::sensor(5).token_part(), "2::,5:,:,:,,");
        assert_eq!(Qos::latched().token_part(), ":1:,1:,:,:,,");

        let node = RosNode {
            domain: 0,
            zid: "aac3178e146ba6f1fc6e6a4085e77f21".into(),
            node_id: 0,
            namespace: "/".into(),
            name: "listener".into(),
        };
        assert_eq!(
            node.node_token(),
            "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
        );
        let sub = RosNode {
            namespace: "/robot1".into(),
            ..node
        };
        let chatter = RosTopic::new("/robot1", "cmd_vel", TWIST, Qos::reliable(10));
        assert_eq!(
            sub.endpoint_token(10, EndpointKind::Subscription, &chatter),
            format!(
                "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%robot1/listener/\
                 %robot1%cmd_vel/geometry_msgs::msg::dds_::Twist_/{}/::,10:,:,:,,",
                TWIST.hash
            )
        );
    }

    #[test]
    fn an_attachment_is_33_bytes_and_reads_back() {
        let a = Attachment {
            sequence: 7,
            source_time_ns: 1_700_000_000_123_456_789,
            gid: gid("@ros2_lv/0/x/0/1/MP/%/%/conav/%odom"),
        };
        let bytes = a.encode();
        assert_eq!(bytes.len(), ATTACHMENT_BYTES);
        assert_eq!(bytes[16], 0x10);
        assert_eq!(Attachment::decode(&bytes).unwrap(), a);
        let e = Attachment::decode(&bytes[..20]).unwrap_err();
        assert!(e.to_string().contains("20 bytes"), "{e}");
        assert_ne!(gid("a"), gid("b"));
    }

    #[test]
    fn names_are_checked() {
        assert!(check_name("--ros2-namespace", "/chair1").is_ok());
        assert!(check_name("--ros2-namespace", "").is_ok());
        assert!(check_name("--ros2-namespace", "chair-1").is_err());
        assert!(check_name("--ros2-namespace", "/1chair").is_err());
        assert!(check_name("--ros2-namespace", "a//b").is_err());
    }
}
