//! The command line's named choices for the library's own enums: clap's `ValueEnum` written
//! here, at the edge, so that the config, the conventions and the composite settings stay free
//! of the command-line parser.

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
}
