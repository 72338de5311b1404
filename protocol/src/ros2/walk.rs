//! Any ROS 2 message whose definition is at hand (a bag carries one per channel), checked
//! byte by byte against it: the `ros2msg` text is parsed (its types, strings, fixed arrays,
//! sequences, bounded ones, nested types resolved in their package), and a CDR payload is
//! walked field by field. A message that does not fit its definition is refused naming the
//! field and the byte where it broke. This reads every type, known here or not; what the
//! chair's own pipeline takes is decoded by `msgs`.

use std::collections::HashMap;

use super::cdr::CdrReader;
use crate::DecodeError;

/// The primitive types of the ROS 2 interface definition language, by size.
fn primitive(name: &str) -> Option<usize> {
    Some(match name {
        "bool" | "byte" | "char" | "int8" | "uint8" => 1,
        "int16" | "uint16" => 2,
        "int32" | "uint32" | "float32" => 4,
        "int64" | "uint64" | "float64" => 8,
        _ => return None,
    })
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Primitive(usize),
    /// A string; `wide` for a wstring: its length in characters, each written in 4 bytes
    /// (Fast-CDR's wide character).
    String {
        wide: bool,
    },
    Nested(String),
}

#[derive(Debug, Clone, PartialEq)]
enum Shape {
    One,
    Fixed(usize),
    Sequence,
}

#[derive(Debug, Clone, PartialEq)]
struct Field {
    name: String,
    kind: Kind,
    shape: Shape,
}

/// Parsed definitions: the message's type and each type's fields, by `pkg/Name`.
#[derive(Debug, Clone, Default)]
pub struct Definitions {
    root: String,
    types: HashMap<String, Vec<Field>>,
}

/// `pkg/msg/Name` or `pkg/Name` as `pkg/Name`.
fn short(name: &str) -> String {
    name.replace("/msg/", "/")
}

/// Sequences longer than this are refused before they are walked.
const MAX_ELEMENTS: usize = 1 << 28;

impl Definitions {
    /// The definitions of `root` (`pkg/msg/Name`) in `text`: its own, then each type it uses
    /// after a line of `=` and `MSG: pkg/Name`.
    pub fn parse(root: &str, text: &str) -> Result<Self, String> {
        let mut defs = Definitions {
            root: short(root),
            types: HashMap::new(),
        };
        let mut current = short(root);
        let mut fields = Vec::new();
        for (n, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            if line.len() >= 3 && line.chars().all(|c| c == '=') {
                defs.types
                    .insert(current.clone(), std::mem::take(&mut fields));
                current = String::new();
                continue;
            }
            if let Some(name) = line.strip_prefix("MSG:") {
                current = short(name.trim());
                continue;
            }
            if current.is_empty() {
                return Err(format!(
                    "line {}: a definition without its `MSG: pkg/Name` line",
                    n + 1
                ));
            }
            let package = current.split('/').next().unwrap_or_default().to_string();
            if let Some(field) =
                parse_field(line, &package).map_err(|e| format!("line {}: {e}", n + 1))?
            {
                fields.push(field);
            }
        }
        if !current.is_empty() {
            defs.types.insert(current, fields);
        }
        Ok(defs)
    }

    /// Walks one CDR payload of the message to its end; the bytes it used.
    pub fn check(&self, payload: &[u8]) -> Result<usize, DecodeError> {
        let mut r = CdrReader::new("CDR", payload)?;
        self.walk(&mut r, &self.root, "", 0)?;
        Ok(r.offset())
    }

    fn walk(
        &self,
        r: &mut CdrReader<'_>,
        ty: &str,
        path: &str,
        depth: usize,
    ) -> Result<(), DecodeError> {
        let missing = |what: String| DecodeError::Binary {
            schema: "CDR",
            field: path.to_string(),
            problem: what,
        };
        if depth > 32 {
            return Err(missing("types nested more than 32 deep".into()));
        }
        let fields = self
            .types
            .get(ty)
            .ok_or_else(|| missing(format!("no definition of {ty} in the schema")))?;
        for f in fields {
            let at = if path.is_empty() {
                f.name.clone()
            } else {
                format!("{path}.{}", f.name)
            };
            let count = match f.shape {
                Shape::One => None,
                Shape::Fixed(n) => Some(n),
                Shape::Sequence => {
                    let n = r.u32(&at)? as usize;
                    // Every element takes a byte at least (strings four).
                    if n > MAX_ELEMENTS || n > r.remaining() {
                        return Err(DecodeError::Binary {
                            schema: "CDR",
                            field: at,
                            problem: format!(
                                "a sequence of {n} elements at byte {}, more than the {} bytes left",
                                r.offset(),
                                r.remaining()
                            ),
                        });
                    }
                    Some(n)
                }
            };
            match (&f.kind, count) {
                (Kind::Primitive(size), n) => r.skip(&at, *size, n.unwrap_or(1))?,
                (Kind::String { wide }, n) => {
                    for _ in 0..n.unwrap_or(1) {
                        let len = r.u32(&at)? as usize;
                        let unit = if *wide { 4 } else { 1 };
                        r.skip(&at, 1, len.saturating_mul(unit))?;
                    }
                }
                (Kind::Nested(name), n) => {
                    for _ in 0..n.unwrap_or(1) {
                        self.walk(r, name, &at, depth + 1)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// One line of a definition: a field, or None for a constant.
fn parse_field(line: &str, package: &str) -> Result<Option<Field>, String> {
    let mut parts = line.split_whitespace();
    let (Some(ty), Some(name)) = (parts.next(), parts.next()) else {
        return Err(format!("`{line}` is not `type name`"));
    };
    // `type NAME=value` (or `NAME = value`): a constant, not in the payload.
    if name.contains('=') || parts.next().is_some_and(|t| t.starts_with('=')) {
        return Ok(None);
    }
    let (base, shape) = match ty.find('[') {
        Some(i) => {
            let inner = ty[i + 1..]
                .strip_suffix(']')
                .ok_or_else(|| format!("`{ty}`: no closing ]"))?;
            let shape = if inner.is_empty() || inner.starts_with("<=") {
                Shape::Sequence
            } else {
                Shape::Fixed(
                    inner
                        .parse()
                        .map_err(|_| format!("`{ty}`: not an array size"))?,
                )
            };
            (&ty[..i], shape)
        }
        None => (ty, Shape::One),
    };
    // `string<=N`: a bounded string is written as a string.
    let base = base.split("<=").next().unwrap_or(base);
    let kind = match base {
        "string" => Kind::String { wide: false },
        "wstring" => Kind::String { wide: true },
        "Header" => Kind::Nested("std_msgs/Header".into()),
        b => match primitive(b) {
            Some(size) => Kind::Primitive(size),
            None if b.contains('/') => Kind::Nested(short(b)),
            None => Kind::Nested(format!("{package}/{b}")),
        },
    };
    Ok(Some(Field {
        name: name.to_string(),
        kind,
        shape,
    }))
}

#[cfg(test)]
mod tests {
    use super::super::defs::schema_text;
    use super::super::msgs;
    use super::*;
    use crate::{Pose2, Twist2};

    #[test]
    fn every_message_the_chair_writes_walks_to_its_end_by_its_own_schema() {
        let odom = msgs::odometry(
            1.5,
            "odom",
            "base_link",
            &Pose2::new(1.0, 2.0, 0.3),
            &Twist2::new(0.4, 0.1),
        );
        let defs = Definitions::parse(msgs::ODOMETRY.name, &schema_text(&msgs::ODOMETRY).unwrap())
            .unwrap();
        assert_eq!(defs.check(&odom).unwrap(), odom.len());
        let path = msgs::path(
            2.0,
            "map",
            &[Pose2::new(0.0, 0.0, 0.0), Pose2::new(1.0, 0.0, 0.0)],
        );
        let defs = Definitions::parse(msgs::PATH.name, &schema_text(&msgs::PATH).unwrap()).unwrap();
        assert_eq!(defs.check(&path).unwrap(), path.len());
        // Cut short, it names the field and the byte.
        let e = defs.check(&path[..path.len() - 8]).unwrap_err().to_string();
        assert!(e.contains("poses.pose.orientation"), "{e}");
    }

    #[test]
    fn definitions_as_rosbag2_writes_them_resolve_in_their_package() {
        // The .msg texts as written in the interface packages: unqualified names in the
        // same package, a constant, a default, a bounded string and a fixed array.
        let text = "Header header\nPoint[] points\nstring<=8 tag\nuint8 KIND=3\nfloat64[2] pair\n\
                    ================================================================================\n\
                    MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
                    ================================================================================\n\
                    MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
                    ================================================================================\n\
                    MSG: test_msgs/Point\nfloat64 x 0\nfloat64 y";
        let defs = Definitions::parse("test_msgs/msg/Thing", text).unwrap();
        let mut w = super::super::cdr::CdrWriter::default();
        w.i32(1).u32(2).string("map").count(2);
        for v in [1.0, 2.0, 3.0, 4.0] {
            w.f64(v);
        }
        w.string("ab").f64(5.0).f64(6.0);
        let bytes = w.finish();
        assert_eq!(defs.check(&bytes).unwrap(), bytes.len());
        let mut huge = super::super::cdr::CdrWriter::default();
        huge.i32(1).u32(2).string("map").count(1 << 30);
        let e = defs.check(&huge.finish()).unwrap_err().to_string();
        assert!(e.contains("points") && e.contains("more than"), "{e}");
        let e = Definitions::parse("a/msg/B", "int32").unwrap_err();
        assert!(e.contains("line 1"), "{e}");
    }
}
