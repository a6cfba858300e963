//! The `Points` attributes a wisp stage holds, and the groups' prim names:
//! one list that the clips, the clip manifest and the stage all follow.

use std::collections::BTreeSet;

use crate::manifest::Group;
use crate::Attributes;

/// One attribute of a group's `Points` prim.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Prop {
    /// Attribute name (`points`, `primvars:displayColor`).
    pub name: &'static str,
    /// USD value type (`point3f[]`).
    pub type_name: &'static str,
    /// Per-point primvar-like data: `interpolation = "vertex"`.
    pub vertex: bool,
}

pub(crate) const fn prop(name: &'static str, type_name: &'static str, vertex: bool) -> Prop {
    Prop {
        name,
        type_name,
        vertex,
    }
}

/// The attributes written for `a`, in the order of the file: what every
/// frame carries (points, colour, opacity, extent), then the optional ones
/// as the cache's `attributes` list them (velocity, id, radius as `widths`,
/// age).
pub(crate) fn props(a: Attributes) -> Vec<Prop> {
    let mut v = vec![
        prop("points", "point3f[]", false),
        prop("primvars:displayColor", "color3f[]", true),
        prop("primvars:displayOpacity", "float[]", true),
        prop("extent", "float3[]", false),
    ];
    if a.velocity {
        v.push(prop("velocities", "vector3f[]", false));
    }
    if a.id {
        v.push(prop("ids", "int64[]", false));
    }
    if a.radius {
        v.push(prop("widths", "float[]", true));
    }
    if a.age {
        v.push(prop("primvars:age", "float[]", true));
    }
    v
}

/// The groups' prim names under `/wisp`: each name made a USD identifier
/// (`[A-Za-z_][A-Za-z0-9_]*`: other characters become `_`, a leading digit
/// gets a `_` before it) and made unique with `_2`, `_3`, ... in group order.
pub fn prim_names(groups: &[Group]) -> Vec<String> {
    let mut taken = BTreeSet::new();
    groups
        .iter()
        .map(|g| {
            let mut base: String = g
                .name
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            if base.is_empty() {
                base.push_str("group");
            }
            if base.starts_with(|c: char| c.is_ascii_digit()) {
                base.insert(0, '_');
            }
            let mut name = base.clone();
            let mut n = 2;
            while !taken.insert(name.clone()) {
                name = format!("{base}_{n}");
                n += 1;
            }
            name
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(name: &str) -> Group {
        Group {
            name: name.into(),
            first: 0,
            count: 1,
        }
    }

    #[test]
    fn names_become_unique_identifiers() {
        let names = prim_names(&[g("smoke"), g("2 dust"), g(""), g("smoke"), g("smoke_2")]);
        assert_eq!(names, ["smoke", "_2_dust", "group", "smoke_2", "smoke_2_2"]);
    }

    #[test]
    fn optional_props_follow_the_attributes() {
        let names: Vec<_> = props(Attributes::NONE).iter().map(|p| p.name).collect();
        assert_eq!(
            names,
            [
                "points",
                "primvars:displayColor",
                "primvars:displayOpacity",
                "extent"
            ]
        );
        assert_eq!(props(Attributes::ALL).len(), 8);
    }
}
