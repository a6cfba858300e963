//! Hand-written (de)serialisation for the contract's value forms that serde's
//! derives cannot express with good messages: colours of 3 or 4 numbers, a
//! hold that is a number or an object, `"zero"` or a vector, and a collider
//! whose geometry key sits beside its contact fields.
//!
//! Every visitor reads through the `SeqAccess`/`MapAccess` it is given, so
//! `serde_path_to_error` still sees each element and key and errors keep their
//! JSON path.

use crate::types::*;
use schemars::{json_schema, JsonSchema, Schema, SchemaGenerator};
use serde::de::{self, value::MapAccessDeserializer, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::borrow::Cow;
use std::fmt;

const COLOR_EXPECTED: &str = "an RGB or RGBA colour: 3 or 4 numbers";

fn color_from_seq<'de, A: SeqAccess<'de>>(mut seq: A) -> Result<Color, A::Error> {
    let mut c = [0.0f32; 4];
    let mut n = 0usize;
    while let Some(x) = seq.next_element::<f32>()? {
        if n == 4 {
            return Err(de::Error::invalid_length(5, &COLOR_EXPECTED));
        }
        c[n] = x;
        n += 1;
    }
    match n {
        3 => Ok(Color::Rgb([c[0], c[1], c[2]])),
        4 => Ok(Color::Rgba(c)),
        _ => Err(de::Error::invalid_length(n, &COLOR_EXPECTED)),
    }
}

impl<'de> Deserialize<'de> for Color {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Color;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(COLOR_EXPECTED)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Color, A::Error> {
                color_from_seq(seq)
            }
        }
        d.deserialize_seq(V)
    }
}

impl<'de> Deserialize<'de> for Paint {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Paint;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an RGB or RGBA colour (3 or 4 numbers) or { \"image\": { ... } }")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Paint, A::Error> {
                color_from_seq(seq).map(Paint::Constant)
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Paint, A::Error> {
                let mut image = None;
                while let Some(key) = map.next_key::<String>()? {
                    if key != "image" {
                        return Err(de::Error::unknown_field(&key, &["image"]));
                    }
                    if image.is_some() {
                        return Err(de::Error::duplicate_field("image"));
                    }
                    image = Some(map.next_value::<ImageShape>()?);
                }
                image
                    .map(|image| Paint::Image { image })
                    .ok_or_else(|| de::Error::missing_field("image"))
            }
        }
        d.deserialize_any(V)
    }
}

impl<'de> Deserialize<'de> for Hold {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Hold;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(
                    "seconds (a number) or { \"duration\": s, \"spring\": k, \"damping\": d }",
                )
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Hold, E> {
                Ok(Hold::Seconds(v as f32))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Hold, E> {
                Ok(Hold::Seconds(v as f32))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Hold, E> {
                Ok(Hold::Seconds(v as f32))
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Hold, A::Error> {
                SpringHold::deserialize(MapAccessDeserializer::new(map)).map(Hold::Spring)
            }
        }
        d.deserialize_any(V)
    }
}

impl<'de> Deserialize<'de> for Lifetime {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Lifetime;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("seconds (a number) or { \"mean\": s, \"jitter\": j }")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Lifetime, E> {
                Ok(Lifetime::Seconds(v as f32))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Lifetime, E> {
                Ok(Lifetime::Seconds(v as f32))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Lifetime, E> {
                Ok(Lifetime::Seconds(v as f32))
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Lifetime, A::Error> {
                RandomLifetime::deserialize(MapAccessDeserializer::new(map)).map(Lifetime::Random)
            }
        }
        d.deserialize_any(V)
    }
}

impl<'de> Deserialize<'de> for ArrivalVelocity {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = ArrivalVelocity;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a velocity [x, y, z], \"zero\" or \"free\"")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<ArrivalVelocity, E> {
                match v {
                    "zero" => Ok(ArrivalVelocity::Zero),
                    "free" => Ok(ArrivalVelocity::Free),
                    other => Err(E::unknown_variant(other, &["zero", "free"])),
                }
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<ArrivalVelocity, A::Error> {
                <[f32; 3]>::deserialize(de::value::SeqAccessDeserializer::new(seq))
                    .map(ArrivalVelocity::Velocity)
            }
        }
        d.deserialize_any(V)
    }
}

impl Serialize for ArrivalVelocity {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            ArrivalVelocity::Zero => s.serialize_str("zero"),
            ArrivalVelocity::Free => s.serialize_str("free"),
            ArrivalVelocity::Velocity(v) => v.serialize(s),
        }
    }
}

impl JsonSchema for ArrivalVelocity {
    fn schema_name() -> Cow<'static, str> {
        "ArrivalVelocity".into()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let vector = generator.subschema_for::<Vec3>();
        json_schema!({
            "description": "Velocity to arrive with (soft landing): [x, y, z] m/s, \"zero\" to arrive at rest (the default), or \"free\" to plan only the position.",
            "oneOf": [ { "const": "zero" }, { "const": "free" }, vector ]
        })
    }
}

impl<'de> Deserialize<'de> for Refine {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Refine;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(
                    "\"none\", \"random\" or { \"schedule\": \"linear\" | \"late\", \"leaf\": n }",
                )
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Refine, E> {
                match v {
                    "none" => Ok(Refine::None),
                    "random" => Ok(Refine::Random),
                    other => Err(E::unknown_variant(other, &["none", "random"])),
                }
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Refine, A::Error> {
                RefineTree::deserialize(MapAccessDeserializer::new(map)).map(Refine::Tree)
            }
        }
        d.deserialize_any(V)
    }
}

impl Serialize for Refine {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Refine::None => s.serialize_str("none"),
            Refine::Random => s.serialize_str("random"),
            Refine::Tree(t) => t.serialize(s),
        }
    }
}

impl JsonSchema for Refine {
    fn schema_name() -> Cow<'static, str> {
        "Refine".into()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let tree = generator.subschema_for::<RefineTree>();
        json_schema!({
            "description": "Path refinement of a density keyframe: { \"schedule\", \"leaf\" } (adaptive kd-tree), \"none\" (centre of mass only) or \"random\" (each particle its own random destination). Default { \"schedule\": \"linear\", \"leaf\": 1 }.",
            "oneOf": [ { "enum": ["none", "random"] }, tree ]
        })
    }
}

impl<'de> Deserialize<'de> for AvoidColliders {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = AvoidColliders;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("true, false or { \"clearance\": m, \"follow\": 0..1 }")
            }
            fn visit_bool<E: de::Error>(self, v: bool) -> Result<AvoidColliders, E> {
                Ok(if v {
                    AvoidColliders::default()
                } else {
                    AvoidColliders::Off
                })
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<AvoidColliders, A::Error> {
                AvoidSettings::deserialize(MapAccessDeserializer::new(map)).map(AvoidColliders::On)
            }
        }
        d.deserialize_any(V)
    }
}

impl Serialize for AvoidColliders {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AvoidColliders::Off => s.serialize_bool(false),
            AvoidColliders::On(a) => a.serialize(s),
        }
    }
}

impl JsonSchema for AvoidColliders {
    fn schema_name() -> Cow<'static, str> {
        "AvoidColliders".into()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let settings = generator.subschema_for::<AvoidSettings>();
        json_schema!({
            "description": "Route paths around the scene's colliders: true (the default), false (straight paths; colliders only bounce particles), or { \"clearance\": m, \"follow\": 0..1 }.",
            "oneOf": [ { "type": "boolean" }, settings ]
        })
    }
}

/// Four numbers: a quaternion `[x, y, z, w]`.
fn quat_from_seq<'de, A: SeqAccess<'de>>(seq: A) -> Result<[f32; 4], A::Error> {
    <[f32; 4]>::deserialize(de::value::SeqAccessDeserializer::new(seq))
}

impl<'de> Deserialize<'de> for InitialOrientation {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = InitialOrientation;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a quaternion [x, y, z, w] or \"random\"")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<InitialOrientation, E> {
                match v {
                    "random" => Ok(InitialOrientation::Random),
                    other => Err(E::unknown_variant(other, &["random"])),
                }
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<InitialOrientation, A::Error> {
                quat_from_seq(seq).map(InitialOrientation::Quat)
            }
        }
        d.deserialize_any(V)
    }
}

impl Serialize for InitialOrientation {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            InitialOrientation::Random => s.serialize_str("random"),
            InitialOrientation::Quat(q) => q.serialize(s),
        }
    }
}

impl JsonSchema for InitialOrientation {
    fn schema_name() -> Cow<'static, str> {
        "InitialOrientation".into()
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "Initial orientation: a unit quaternion [x, y, z, w] or \"random\".",
            "oneOf": [ { "const": "random" },
                       { "type": "array", "items": { "type": "number" }, "minItems": 4, "maxItems": 4 } ]
        })
    }
}

impl<'de> Deserialize<'de> for OrientationTo {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = OrientationTo;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(
                    "a quaternion [x, y, z, w], \"initial\" or { \"align\": \"normal\" | \"velocity\", \"up\": [x, y, z] }",
                )
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<OrientationTo, E> {
                match v {
                    "initial" => Ok(OrientationTo::Initial),
                    other => Err(E::unknown_variant(other, &["initial"])),
                }
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<OrientationTo, A::Error> {
                quat_from_seq(seq).map(OrientationTo::Quat)
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<OrientationTo, A::Error> {
                Align::deserialize(MapAccessDeserializer::new(map)).map(OrientationTo::Align)
            }
        }
        d.deserialize_any(V)
    }
}

impl Serialize for OrientationTo {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            OrientationTo::Initial => s.serialize_str("initial"),
            OrientationTo::Quat(q) => q.serialize(s),
            OrientationTo::Align(a) => a.serialize(s),
        }
    }
}

impl JsonSchema for OrientationTo {
    fn schema_name() -> Cow<'static, str> {
        "OrientationTo".into()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let align = generator.subschema_for::<Align>();
        json_schema!({
            "description": "Target orientation: a unit quaternion [x, y, z, w], \"initial\", or { \"align\": \"normal\" | \"velocity\", \"up\": [x, y, z] }.",
            "oneOf": [ { "const": "initial" },
                       { "type": "array", "items": { "type": "number" }, "minItems": 4, "maxItems": 4 },
                       align ]
        })
    }
}

const COLLIDER_FIELDS: &[&str] = &[
    "plane",
    "sphere",
    "box",
    "mesh",
    "bounce",
    "friction",
    "motion",
    "interpolation",
    "pivot",
];

/// A shape's `motion`, `interpolation` and `pivot`, read beside its kind key.
#[derive(Default)]
struct MotionFields {
    keys: Option<Vec<MotionKey>>,
    interpolation: Option<Interpolation>,
    pivot: Option<Vec3>,
}

impl MotionFields {
    /// Reads the value of `key` when it is one of the motion fields.
    fn read<'de, A: MapAccess<'de>>(&mut self, key: &str, map: &mut A) -> Result<bool, A::Error> {
        fn once<T, E: de::Error>(slot: &mut Option<T>, key: &str, v: T) -> Result<(), E> {
            if slot.replace(v).is_some() {
                return Err(E::custom(format_args!("duplicate field `{key}`")));
            }
            Ok(())
        }
        match key {
            "motion" => once(&mut self.keys, key, map.next_value()?)?,
            "interpolation" => once(&mut self.interpolation, key, map.next_value()?)?,
            "pivot" => once(&mut self.pivot, key, map.next_value()?)?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The motion, if any; `interpolation` or `pivot` without one is an error.
    fn finish<E: de::Error>(self) -> Result<Option<Motion>, E> {
        match self.keys {
            Some(motion) => Ok(Some(Motion {
                motion,
                interpolation: self.interpolation.unwrap_or_default(),
                pivot: self.pivot.unwrap_or_default(),
            })),
            None if self.interpolation.is_some() || self.pivot.is_some() => Err(E::custom(
                "`interpolation` and `pivot` belong to a `motion`, which is missing",
            )),
            None => Ok(None),
        }
    }
}

const SHAPE_KINDS: &[&str] = &["sphere", "box", "polygon", "text", "image", "mesh", "file"];
const MOVING_FIELDS: &[&str] = &[
    "sphere",
    "box",
    "polygon",
    "text",
    "image",
    "mesh",
    "file",
    "motion",
    "interpolation",
    "pivot",
];

/// The schema of a shape's `motion` array.
fn motion_schema(generator: &mut SchemaGenerator) -> serde_json::Value {
    serde_json::json!({
        "description": "Poses keyed in time (t, translate, rotate in degrees XYZ, scale), in increasing t; held before the first and after the last.",
        "type": "array",
        "minItems": 1,
        "items": generator.subschema_for::<MotionKey>()
    })
}

static PIVOT_SCHEMA: std::sync::LazyLock<serde_json::Value> = std::sync::LazyLock::new(|| {
    serde_json::json!({
        "description": "The point a motion's rotation and scale turn about, m. Default [0, 0, 0].",
        "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3
    })
});

impl<'de> Deserialize<'de> for Moving {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Moving;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a shape: { \"sphere\" | \"box\" | \"polygon\" | \"text\" | \"image\" | \"mesh\" | \"file\": ..., \"motion\"? }")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Moving, A::Error> {
                let mut shape: Option<Shape> = None;
                let mut motion = MotionFields::default();
                while let Some(key) = map.next_key::<String>()? {
                    if motion.read(&key, &mut map)? {
                        continue;
                    }
                    if !SHAPE_KINDS.contains(&key.as_str()) {
                        return Err(de::Error::unknown_field(&key, MOVING_FIELDS));
                    }
                    if let Some(prev) = &shape {
                        return Err(de::Error::custom(format_args!(
                            "this object names one kind, found both `{}` and `{key}`",
                            prev.kind()
                        )));
                    }
                    shape = Some(match key.as_str() {
                        "sphere" => Shape::Sphere(map.next_value()?),
                        "box" => Shape::Box(map.next_value()?),
                        "polygon" => Shape::Polygon(map.next_value()?),
                        "text" => Shape::Text(map.next_value()?),
                        "image" => Shape::Image(map.next_value()?),
                        "mesh" => Shape::Mesh(map.next_value()?),
                        _ => Shape::File(map.next_value()?),
                    });
                }
                let shape = shape.ok_or_else(|| {
                    de::Error::custom(
                        "a shape needs a kind: `sphere`, `box`, `polygon`, `text`, `image`, `mesh` or `file`",
                    )
                })?;
                Ok(Moving {
                    shape,
                    motion: motion.finish()?,
                })
            }
        }
        d.deserialize_map(V)
    }
}

impl Serialize for Moving {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(None)?;
        match &self.shape {
            Shape::Sphere(x) => m.serialize_entry("sphere", x)?,
            Shape::Box(x) => m.serialize_entry("box", x)?,
            Shape::Polygon(x) => m.serialize_entry("polygon", x)?,
            Shape::Text(x) => m.serialize_entry("text", x)?,
            Shape::Image(x) => m.serialize_entry("image", x)?,
            Shape::Mesh(x) => m.serialize_entry("mesh", x)?,
            Shape::File(x) => m.serialize_entry("file", x)?,
        }
        if let Some(mo) = &self.motion {
            m.serialize_entry("motion", &mo.motion)?;
            m.serialize_entry("interpolation", &mo.interpolation)?;
            m.serialize_entry("pivot", &mo.pivot)?;
        }
        m.end()
    }
}

impl JsonSchema for Moving {
    fn schema_name() -> Cow<'static, str> {
        "MovingShape".into()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let keys = motion_schema(generator);
        let interpolation = generator.subschema_for::<Interpolation>();
        let kinds = [
            ("sphere", generator.subschema_for::<SphereShape>()),
            ("box", generator.subschema_for::<BoxShape>()),
            ("polygon", generator.subschema_for::<PolygonShape>()),
            ("text", generator.subschema_for::<TextShape>()),
            ("image", generator.subschema_for::<ImageShape>()),
            ("mesh", generator.subschema_for::<MeshShape>()),
            (
                "file",
                json_schema!({
                    "type": "string",
                    "description": "A target saved by `wisp boundary` / `wisp text`: a .glb file, relative to the scene file's folder."
                }),
            ),
        ];
        let variants: Vec<serde_json::Value> = kinds
            .into_iter()
            .map(|(key, schema)| {
                serde_json::json!({
                    "type": "object",
                    "description": format!("A {key} shape, still or moving."),
                    "required": [key],
                    "properties": {
                        key: schema,
                        "motion": keys,
                        "interpolation": interpolation,
                        "pivot": PIVOT_SCHEMA.clone()
                    },
                    "additionalProperties": false
                })
            })
            .collect();
        json_schema!({
            "description": "A shape (one kind key) that may move: `motion` (poses keyed in time), `interpolation`, `pivot` beside the kind key.",
            "oneOf": variants
        })
    }
}

impl<'de> Deserialize<'de> for Collider {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Collider;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a collider: { \"plane\" | \"sphere\" | \"box\" | \"mesh\": { ... }, \"bounce\", \"friction\" }")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Collider, A::Error> {
                let mut shape: Option<ColliderShape> = None;
                let mut bounce = None;
                let mut friction = None;
                let mut motion = MotionFields::default();
                while let Some(key) = map.next_key::<String>()? {
                    if motion.read(&key, &mut map)? {
                        continue;
                    }
                    match key.as_str() {
                        "bounce" | "friction" => {
                            let slot = if key == "bounce" {
                                &mut bounce
                            } else {
                                &mut friction
                            };
                            if slot.is_some() {
                                return Err(de::Error::custom(format_args!(
                                    "duplicate field `{key}`"
                                )));
                            }
                            *slot = Some(map.next_value::<f32>()?);
                        }
                        "plane" | "sphere" | "box" | "mesh" => {
                            if let Some(prev) = &shape {
                                return Err(de::Error::custom(format_args!(
                                    "a collider has one geometry, found both `{}` and `{key}`",
                                    prev.kind()
                                )));
                            }
                            shape = Some(match key.as_str() {
                                "plane" => ColliderShape::Plane(map.next_value()?),
                                "sphere" => ColliderShape::Sphere(map.next_value()?),
                                "box" => ColliderShape::Box(map.next_value()?),
                                _ => ColliderShape::Mesh(map.next_value()?),
                            });
                        }
                        other => return Err(de::Error::unknown_field(other, COLLIDER_FIELDS)),
                    }
                }
                let shape = shape.ok_or_else(|| {
                    de::Error::custom(
                        "a collider needs a geometry: `plane`, `sphere`, `box` or `mesh`",
                    )
                })?;
                Ok(Collider {
                    shape,
                    motion: motion.finish()?,
                    bounce: bounce.unwrap_or(DEFAULT_BOUNCE),
                    friction: friction.unwrap_or(DEFAULT_FRICTION),
                })
            }
        }
        d.deserialize_map(V)
    }
}

impl JsonSchema for Collider {
    fn schema_name() -> Cow<'static, str> {
        "Collider".into()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let plane = generator.subschema_for::<PlaneCollider>();
        let sphere = generator.subschema_for::<SphereShape>();
        let cube = generator.subschema_for::<BoxShape>();
        let mesh = generator.subschema_for::<MeshCollider>();
        let motion_keys = motion_schema(generator);
        let interpolation = generator.subschema_for::<Interpolation>();
        let geometry = |key: &str, desc: &str, schema: Schema| {
            json_schema!({
                "type": "object",
                "description": desc,
                "required": [key],
                "properties": {
                    key: schema,
                    "bounce": { "$ref": "#/$defs/ColliderBounce" },
                    "friction": { "$ref": "#/$defs/ColliderFriction" },
                    "motion": motion_keys,
                    "interpolation": interpolation,
                    "pivot": PIVOT_SCHEMA.clone()
                },
                "additionalProperties": false
            })
        };
        let defs = generator.definitions_mut();
        defs.insert(
            "ColliderBounce".into(),
            serde_json::json!({
                "description": "Restitution of the normal velocity, 0 (none) to 1 (elastic). Default 0.2.",
                "type": "number", "minimum": 0.0, "maximum": 1.0, "default": DEFAULT_BOUNCE
            }),
        );
        defs.insert(
            "ColliderFriction".into(),
            serde_json::json!({
                "description": "Fraction of the tangential velocity lost on contact, 0 to 1. Default 0.3.",
                "type": "number", "minimum": 0.0, "maximum": 1.0, "default": DEFAULT_FRICTION
            }),
        );
        json_schema!({
            "description": "A solid obstacle: one geometry key (plane, sphere, box or mesh) beside its contact response (bounce, friction).",
            "oneOf": [
                geometry("plane", "The solid half-space below a plane.", plane),
                geometry("sphere", "A solid ball.", sphere),
                geometry("box", "A solid axis-aligned box.", cube),
                geometry("mesh", "A closed triangle mesh.", mesh)
            ]
        })
    }
}

/// `output.instance`: a mesh name (`"quad"` or a file) or `{ "mesh", "scale" }`.
pub(crate) fn instance<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Instance>, D::Error> {
    struct V;
    impl<'de> Visitor<'de> for V {
        type Value = Option<Instance>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("\"quad\", a mesh file, or { \"mesh\": \"quad\" | file, \"scale\": s }")
        }
        fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
            Ok(Some(Instance {
                mesh: v.into(),
                scale: 1.0,
            }))
        }
        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
            Instance::deserialize(MapAccessDeserializer::new(map)).map(Some)
        }
    }
    d.deserialize_any(V)
}

/// The schema of `output.instance`.
pub(crate) fn instance_schema(generator: &mut SchemaGenerator) -> Schema {
    let settings = generator.subschema_for::<Instance>();
    json_schema!({
        "description": "A mesh drawn at every particle in glb frames (EXT_mesh_gpu_instancing): \"quad\", a mesh file (OBJ, glTF, STL, PLY), or { \"mesh\": \"quad\" | file, \"scale\": s }.",
        "oneOf": [ { "type": "string" }, settings ]
    })
}
