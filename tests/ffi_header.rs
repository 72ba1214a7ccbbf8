//! include/vastworld.h against src/ffi: the same functions and struct fields (their sizes
//! are checked at run time through `struct_size`; scripts/cpp-example compiles the header).

use std::collections::BTreeSet;
use std::path::Path;

use vastworld::ffi::{VW_ABI_VERSION, VW_FEATURE_GEOMETRY_SHADER};

/// The header declares exactly the functions src/ffi exports, and each struct with the
/// fields of its Rust twin in the same order (the sizes are checked at run time through
/// `struct_size`).
#[test]
fn header_matches_the_exported_abi() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let header = std::fs::read_to_string(root.join("include/vastworld.h")).unwrap();
    let rust: String = [
        "mod.rs",
        "context.rs",
        "scene.rs",
        "render.rs",
        "images.rs",
        "views.rs",
        "city.rs",
        "shafts.rs",
    ]
    .iter()
    .map(|f| std::fs::read_to_string(root.join("src/ffi").join(f)).unwrap())
    .collect();
    let names = |text: &str, after: &str| -> BTreeSet<String> {
        text.match_indices(after)
            .map(|(i, _)| {
                text[i + after.len()..]
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect()
            })
            .collect()
    };
    let exported = names(&rust, "extern \"C\" fn ");
    let declared: BTreeSet<String> = names(&header, " vw_")
        .into_iter()
        .chain(names(&header, "*vw_"))
        .filter(|n| header.contains(&format!("vw_{n}(")))
        .map(|n| format!("vw_{n}"))
        .collect();
    assert!(exported.len() >= 18, "{exported:?}");
    assert_eq!(declared, exported);
    for s in [
        "VwContextDesc",
        "VwAdoptDesc",
        "VwSceneInfo",
        "VwCamera",
        "VwTraceOptions",
        "VwMatrixCamera",
        "VwDepthRange",
        "VwImageTarget",
        "VwViews",
        "VwViewsOptions",
        "VwCityView",
        "VwShaftOptions",
    ] {
        let c = &header[header.find(&format!("typedef struct {s} {{")).unwrap()..];
        let c = &c[..c.find('}').unwrap()];
        let c_fields: Vec<&str> = c
            .lines()
            .skip(1)
            .filter_map(|l| l.split(';').next().filter(|_| l.contains(';')))
            .map(|d| d.trim().rsplit([' ', '*']).next().unwrap().split('[').next().unwrap())
            .collect();
        let r = &rust[rust.find(&format!("pub struct {s} {{")).unwrap()..];
        let r = &r[..r.find('}').unwrap()];
        let r_fields: Vec<&str> = r
            .lines()
            .skip(1)
            .filter_map(|l| l.trim().strip_prefix("pub "))
            .filter_map(|l| l.split(':').next())
            .collect();
        assert_eq!(c_fields, r_fields, "{s}");
    }
    for (status, value) in [("VW_OK", 0), ("VW_ERROR_INVALID_ARGUMENT", 1), ("VW_ERROR_INTERNAL", 5)] {
        assert!(header.contains(&format!("{status} = {value}")), "{status}");
    }
    assert!(header.contains(&format!("#define VW_ABI_VERSION {}u", VW_ABI_VERSION)));
    assert!(header.contains(&format!("VW_FEATURE_GEOMETRY_SHADER {VW_FEATURE_GEOMETRY_SHADER}u")));
    for (name, v) in [
        ("VW_VIEWS_MEGAVIEWS", vastworld::ffi::VW_VIEWS_MEGAVIEWS),
        ("VW_VIEWS_MANYLODS", vastworld::ffi::VW_VIEWS_MANYLODS),
        ("VW_VIEWS_BRUTE_FORCE", vastworld::ffi::VW_VIEWS_BRUTE_FORCE),
    ] {
        assert!(header.contains(&format!("#define {name} {v}u")), "{name}");
    }
}
