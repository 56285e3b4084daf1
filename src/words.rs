//! How counts read in what arsynth prints: "1 sequence", "2 sequences".

/// "N thing" or "N things" ("N meshes": a word ending in s, x, sh or ch takes "es").
pub(crate) fn plural(n: usize, thing: &str) -> String {
    let es = ["s", "x", "sh", "ch"].iter().any(|end| thing.ends_with(end));
    format!(
        "{n} {thing}{}",
        if n == 1 {
            ""
        } else if es {
            "es"
        } else {
            "s"
        }
    )
}

/// "was" or "were", for `n` things.
pub(crate) fn were(n: usize) -> &'static str {
    if n == 1 {
        "was"
    } else {
        "were"
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn one_is_singular() {
        assert_eq!(super::plural(1, "unit"), "1 unit");
        assert_eq!(super::plural(0, "unit"), "0 units");
        assert_eq!(super::plural(3, "TFRecord shard"), "3 TFRecord shards");
        assert_eq!((super::plural(2, "mesh"), super::plural(1, "mesh")), ("2 meshes".to_string(), "1 mesh".to_string()));
        assert_eq!((super::were(1), super::were(2)), ("was", "were"));
    }
}
