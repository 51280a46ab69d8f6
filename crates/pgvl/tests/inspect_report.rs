//! `pgvl inspect` reports what a file holds and draws a contact sheet.

mod common;

use common::{generate_small, pgvl};

#[test]
fn inspect_prints_tensors_metadata_and_episodes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    generate_small(&out, &[]);
    let o = pgvl(&["inspect", out.join("test.safetensors").to_str().unwrap()]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    for needle in
        ["episode_offsets", "x_next", "image", "split           test", "world           grid", "20 episodes"]
    {
        assert!(text.contains(needle), "missing `{needle}` in:\n{text}");
    }
    assert!(text.contains("values 0: "), "u8 images list their distinct values:\n{text}");

    let o = pgvl(&["inspect", out.join("plan.safetensors").to_str().unwrap(), "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(json["episodes"]["episodes"], 60);
    assert_eq!(json["metadata"]["split"], "plan");
    let u = json["tensors"].as_array().unwrap().iter().find(|t| t["name"] == "u").unwrap();
    assert_eq!((u["min"].as_f64(), u["max"].as_f64()), (Some(-1.0), Some(1.0)));
}

#[test]
fn contact_sheets_for_every_split() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    generate_small(&out, &[]);
    for split in ["plan", "demo", "auto", "test"] {
        let png = tmp.path().join(format!("{split}.png"));
        let file = out.join(format!("{split}.safetensors"));
        let o = pgvl(&["inspect", file.to_str().unwrap(), "--png", png.to_str().unwrap(), "--tiles", "6"]);
        assert!(o.status.success(), "{split}: {}", common::stderr(&o));
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // 6 tiles in 4 columns: 2 rows of 128-pixel tiles with 4-pixel gaps.
        let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((width, height), (4 * 132 + 4, 2 * 132 + 4), "{split}");
    }
}
