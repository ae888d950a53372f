//! The mapper's memory against `max_voxels`: fills a voxel map with ever new voxels (a
//! vehicle that never comes back) up to three times its bound and prints the process's RSS
//! on the way, so the bound shows.
//!
//! `cargo run --release -p kestrel-mapper --example map_memory [MAX_VOXELS]` (default the
//! shipped 2 000 000).

use kestrel_mapper::voxel_map::VoxelMap;
use kestrel_types::WorldPoint;

fn rss_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let max_voxels: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(2_000_000);
    let mut map = VoxelMap::new(0.05, max_voxels);
    println!("max_voxels {max_voxels}: RSS {:.1} MB empty", rss_mb());
    // A scan-sized batch of 500 new voxels at a time: a 100 × 5 patch of a wall moving on.
    let mut batch = vec![WorldPoint { position_m: [0.0; 3], intensity: 1.0 }; 500];
    let total = 3 * max_voxels;
    let mut made = 0usize;
    let mut scratch = Vec::with_capacity(4096);
    let mut next_report = max_voxels / 4;
    while made < total {
        for (k, p) in batch.iter_mut().enumerate() {
            let n = made + k;
            // Voxel centres, so no two points share a cell by rounding.
            let centre = |i: usize| (i as f32 + 0.5) * 0.05;
            p.position_m = [centre(n / 5000), centre(n % 100), centre((n / 100) % 50)];
        }
        map.insert(&batch);
        made += batch.len();
        // The daemon takes the changed voxels every 500 ms (about every 5 scans at 10 Hz).
        if (made / batch.len()).is_multiple_of(5) {
            let _ = map.take_updates(4096, &mut scratch, |_| Ok::<(), ()>(()));
        }
        if made >= next_report {
            let fill = made as f64 / max_voxels as f64;
            println!("{made:>10} voxels made ({fill:.2} × max_voxels): {:>9} kept, RSS {:7.1} MB", map.len(), rss_mb());
            next_report += max_voxels / 4;
        }
    }
    println!("evicted {}; RSS {:.1} MB at the end", map.stats().evicted, rss_mb());
}
