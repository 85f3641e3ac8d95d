//! PCA agrees with scikit-learn's `PCA(n_components=k)` within 1e-6 —
//! components (signs included), explained variance and its ratio, and the
//! transformed data — on random and on rank-deficient data.

mod common;

use std::process::Command;

use common::uniform;

use pwf_analyzer::pca::Pca;

fn random(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut s = seed;
    // Features of different scales, so the variances are well separated.
    (0..n)
        .map(|_| (0..d).map(|j| uniform(&mut s) * (1.0 + j as f64)).collect())
        .collect()
}

/// Rank-`r` data in `d` features: random loadings of `r` latent factors.
fn rank_deficient(n: usize, d: usize, r: usize, seed: u64) -> Vec<Vec<f64>> {
    let latent = random(n, r, seed);
    let loadings = random(r, d, seed + 1);
    latent
        .iter()
        .map(|z| {
            (0..d)
                .map(|j| (0..r).map(|k| z[k] * loadings[k][j]).sum::<f64>() + 3.0)
                .collect()
        })
        .collect()
}

fn close(name: &str, what: &str, ours: &[f64], theirs: &[f64]) {
    assert_eq!(ours.len(), theirs.len(), "{name} {what}: lengths");
    let diff = ours
        .iter()
        .zip(theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(diff <= 1e-6, "{name} {what}: max |ours - sklearn| = {diff}");
}

#[test]
fn pca_matches_scikit_learn_on_random_and_rank_deficient_data() {
    let dir = common::scratch("sklearn");
    // (name, data, k): for rank-deficient data only the components with
    // variance are unique, so k stays at the rank.
    let cases: Vec<(&str, Vec<Vec<f64>>, usize)> = vec![
        ("random-200x12", random(200, 12, 1), 5),
        ("random-50x8-all", random(50, 8, 2), 8),
        ("wide-10x30", random(10, 30, 3), 4),
        ("rank3-100x10", rank_deficient(100, 10, 3, 4), 3),
        ("rank1-40x6", rank_deficient(40, 6, 1, 5), 1),
    ];
    let manifest: Vec<serde_json::Value> = cases
        .iter()
        .map(|(name, rows, k)| {
            let data = dir.join(format!("{name}.f64"));
            let bytes: Vec<u8> = rows.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            std::fs::write(&data, bytes).unwrap();
            serde_json::json!({"n": rows.len(), "d": rows[0].len(), "k": k, "data": data, "out": dir.join(format!("{name}.json"))})
        })
        .collect();
    let manifest_path = dir.join("manifest.json");
    std::fs::write(&manifest_path, serde_json::to_string(&manifest).unwrap()).unwrap();
    let output = Command::new(common::python_with("sklearn"))
        .arg(common::script("sklearn_pca.py"))
        .arg(&manifest_path)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "scikit-learn failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );

    for ((name, rows, k), case) in cases.iter().zip(&manifest) {
        let reference: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(case["out"].as_str().unwrap()).unwrap())
                .unwrap();
        let field =
            |key: &str| -> Vec<f64> { serde_json::from_value(reference[key].clone()).unwrap() };
        let rows_of = |key: &str| -> Vec<Vec<f64>> {
            serde_json::from_value(reference[key].clone()).unwrap()
        };
        let pca = Pca::fit(rows, *k).unwrap();
        close(name, "mean", &pca.mean, &field("mean"));
        close(
            name,
            "explained variance",
            &pca.explained_variance,
            &field("explained_variance"),
        );
        close(
            name,
            "explained variance ratio",
            &pca.explained_variance_ratio,
            &field("explained_variance_ratio"),
        );
        for (i, (ours, theirs)) in pca.components.iter().zip(rows_of("components")).enumerate() {
            close(name, &format!("component {i}"), ours, &theirs);
        }
        for (row, theirs) in rows.iter().zip(rows_of("transformed")) {
            close(name, "transformed", &pca.transform(row).unwrap(), &theirs);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
