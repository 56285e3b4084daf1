//! The command line's named choices for the library's own enums: clap's `ValueEnum` written
//! here, at the edge, so that the config, the conventions and the composite settings stay free
//! of the command-line parser.

use crate::capture::Format;
use crate::composite::config::Blend;
use crate::config::TargetsKind;
use crate::conventions::ImageRotation;
use clap::builder::PossibleValue;
use clap::ValueEnum;

/// `impl ValueEnum for $t`, each variant with its name on the command line and its help.
macro_rules! choices {
    ($t:ty { $($variant:ident => $name:literal: $help:literal),+ $(,)? }) => {
        impl ValueEnum for $t {
            fn value_variants<'a>() -> &'a [Self] {
                &[$(<$t>::$variant),+]
            }

            fn to_possible_value(&self) -> Option<PossibleValue> {
                Some(match self {
                    $(<$t>::$variant => PossibleValue::new($name).help($help)),+
                })
            }
        }
    };
}

choices!(TargetsKind {
    None => "none": "no training targets",
    Mobilepose => "mobilepose": "MobilePose heatmap, offsets and shape targets (.npy) beside each frame",
});

choices!(ImageRotation {
    None => "none": "stored as the sensor sees it",
    Clockwise => "clockwise": "the sensor image turned 90° clockwise",
    Counterclockwise => "counterclockwise": "the sensor image turned 90° counter-clockwise",
});

choices!(Blend {
    None => "none": "binary alpha: hard edges",
    Gaussian => "gaussian": "Gaussian-blurred alpha",
    Box => "box": "box-blurred alpha",
    Motion => "motion": "object and alpha smeared along a random direction",
    Poisson => "poisson": "seamless cloning",
    All => "all": "every mode, each on the same layout",
});

/// `--format`: a capture format, or detected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatChoice {
    Auto,
    Scannerapp,
    Record3d,
    Stray,
    Arkitscenes,
    Transforms,
}

impl FormatChoice {
    pub(crate) fn format(self) -> Option<Format> {
        Some(match self {
            FormatChoice::Auto => return None,
            FormatChoice::Scannerapp => Format::Scannerapp,
            FormatChoice::Record3d => Format::Record3d,
            FormatChoice::Stray => Format::Stray,
            FormatChoice::Arkitscenes => Format::Arkitscenes,
            FormatChoice::Transforms => Format::Transforms,
        })
    }
}

choices!(FormatChoice {
    Auto => "auto": "detected from what the capture holds",
    Scannerapp => "scannerapp": "3D Scanner App's \"All Data\" export (a folder of frame_NNNNN.json/.jpg)",
    Record3d => "record3d": "Record3D's .r3d",
    Stray => "stray": "Stray Scanner's export (odometry.csv, rgb.mp4 or frames)",
    Arkitscenes => "arkitscenes": "ARKitScenes raw (lowres_wide/, lowres_wide.traj)",
    Transforms => "transforms": "nerfstudio / instant-ngp transforms.json (Polycam, Record3D, KIRI, Metashape, COLMAP)",
});

#[cfg(test)]
mod tests {
    use super::*;

    /// The command line's names are the config's (serde's), so a value reads the same in both.
    #[test]
    fn names_match_the_config_files() {
        fn check<T: ValueEnum + serde::Serialize>() {
            for v in T::value_variants() {
                let name = v.to_possible_value().unwrap().get_name().to_string();
                assert_eq!(serde_json::to_value(v).unwrap(), serde_json::Value::String(name));
            }
        }
        check::<TargetsKind>();
        check::<ImageRotation>();
        check::<Blend>();
    }

    /// Every named format is one the importer reads, under the same name.
    #[test]
    fn formats_match_the_importer() {
        for v in FormatChoice::value_variants() {
            let name = v.to_possible_value().unwrap().get_name().to_string();
            match v.format() {
                None => assert_eq!(name, "auto"),
                Some(f) => assert_eq!(f.key(), name),
            }
        }
        assert_eq!(FormatChoice::value_variants().len(), crate::capture::Format::ALL.len() + 1);
    }
}
