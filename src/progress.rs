//! The progress bar long jobs show on stderr (checking, compositing, exporting): one look for
//! all of them.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` steps, `label` before it and `unit` after the count ("frames", or "" for
/// none); hidden unless `shown`.
pub(crate) fn bar(shown: bool, len: usize, label: &str, unit: &str) -> ProgressBar {
    if !shown {
        return ProgressBar::hidden();
    }
    let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
    let template = format!("{{spinner}} {label} [{{bar:40}}] {{pos}}/{{len}}{unit} ({{per_sec}}, eta {{eta}})");
    let bar = ProgressBar::new(len as u64);
    bar.set_style(ProgressStyle::with_template(&template).expect("a valid template").progress_chars("=> "));
    bar
}

#[cfg(test)]
mod tests {
    #[test]
    fn hidden_unless_shown() {
        assert!(super::bar(false, 10, "checking", "frames").is_hidden());
        assert_eq!(super::bar(true, 10, "BOP export", "frames").length(), Some(10));
    }
}
