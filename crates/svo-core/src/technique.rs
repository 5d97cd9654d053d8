//! What a frame is asked to be: a [`Technique`] — one of the single-hit [`Mode`]s, or path
//! tracing — with the names the command line and the viewer use.

/// A render mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Sun (N·L, one shadow ray) plus sky light on the voxel's colour; emissive voxels glow.
    Shaded,
    /// The baseline's flat shading: colour x (0.35 + 0.65 |N·L|), L = (0.4, 0.3, 0.866), no
    /// shadow, background (40, 40, 50). The benchmark mode.
    Primary,
    /// Face normals, `(n + 1) / 2`.
    Normals,
    /// Distance from the eye, white near, black far (over the scene's bounding sphere).
    Depth,
    /// The voxel's colour, unlit.
    Albedo,
    /// White where a ray hits, black where it misses.
    Mask,
    /// Traversal steps per pixel as a heat map (blue few, red many).
    Steps,
    /// Voxel cone tracing: emission, the sun with a shadow ray, and indirect light gathered by
    /// cones through the octree's pre-filtered radiance (`svo-light`).
    Vct,
    /// The cone-traced indirect light alone (times the albedo).
    VctIndirect,
}

impl Mode {
    /// Every mode with its command-line name.
    pub const ALL: [(&'static str, Mode); 9] = [
        ("shaded", Mode::Shaded),
        ("primary", Mode::Primary),
        ("normals", Mode::Normals),
        ("depth", Mode::Depth),
        ("albedo", Mode::Albedo),
        ("mask", Mode::Mask),
        ("steps", Mode::Steps),
        ("vct", Mode::Vct),
        ("vct-indirect", Mode::VctIndirect),
    ];

    /// The mode of a name.
    pub fn from_name(name: &str) -> Option<Mode> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|&(_, m)| m)
    }

    /// The mode's name.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(_, m)| *m == self).map(|&(n, _)| n).unwrap_or("?")
    }

    /// Whether the mode gathers light by cone tracing (and needs the injected radiance).
    pub fn cone_traced(self) -> bool {
        matches!(self, Mode::Vct | Mode::VctIndirect)
    }
}

/// How a frame is made: the one choice both renderers, the command line, the bench and the
/// viewer share.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Technique {
    /// A single-hit mode: one primary ray per pixel (and a shadow ray in `shaded`).
    Direct(Mode),
    /// Monte Carlo path tracing (`gi`), progressive.
    PathTrace,
}

impl Technique {
    /// Every technique with its name: the modes (from [`Mode::ALL`]), then `gi`.
    pub const ALL: [(&'static str, Technique); Mode::ALL.len() + 1] = {
        let mut all = [("gi", Technique::PathTrace); Mode::ALL.len() + 1];
        let mut i = 0;
        while i < Mode::ALL.len() {
            all[i] = (Mode::ALL[i].0, Technique::Direct(Mode::ALL[i].1));
            i += 1;
        }
        all
    };

    /// The technique of a name.
    pub fn from_name(name: &str) -> Option<Technique> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|&(_, t)| t)
    }

    /// The technique's name.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(_, t)| *t == self).map(|&(n, _)| n).unwrap_or("?")
    }

    /// The names, comma-separated, for messages.
    pub fn names() -> String {
        Self::ALL.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for (name, m) in Mode::ALL {
            assert_eq!(Mode::from_name(name), Some(m));
            assert_eq!(m.name(), name);
        }
        assert_eq!(Mode::from_name("nope"), None);
    }

    #[test]
    fn technique_names_cover_every_mode_and_gi() {
        for (name, t) in Technique::ALL {
            assert_eq!(Technique::from_name(name), Some(t));
            assert_eq!(t.name(), name);
        }
        for (name, m) in Mode::ALL {
            assert_eq!(Technique::from_name(name), Some(Technique::Direct(m)));
        }
        assert_eq!(Technique::from_name("gi"), Some(Technique::PathTrace));
        assert_eq!(Technique::from_name("sparkly"), None);
    }
}
