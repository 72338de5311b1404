//! A map file at building scale: the campus floor (150 m × 220 m at 5 cm, 13.2 M cells;
//! `conav_robot::planning::floors::campus`) saved and loaded, with the file's size printed.

use conav_mapstore::{load, save, StoredMap};
use conav_robot::planning::floors::campus;
use criterion::{criterion_group, criterion_main, Criterion};

fn building_store(c: &mut Criterion) {
    let map = StoredMap {
        grid: campus(),
        destinations: Vec::new(),
        source: "the campus floor of the store benchmark".into(),
        keyframes: Vec::new(),
        edges: Vec::new(),
        missing: Vec::new(),
    };
    let dir = std::env::temp_dir().join(format!("conav-store-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    let path = dir.join("campus.db");
    save(&path, &map).expect("saved");
    let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
    eprintln!(
        "campus map file: {} cells, {:.1} MB on disk",
        map.grid.cells.len(),
        bytes as f64 / 1e6
    );
    let mut g = c.benchmark_group("map_store_campus");
    g.sample_size(10);
    g.bench_function("save", |b| b.iter(|| save(&path, &map)));
    g.bench_function("load", |b| b.iter(|| load(&path)));
    g.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, building_store);
criterion_main!(benches);
