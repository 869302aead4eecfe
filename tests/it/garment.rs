//! Garment databases: writer/reader round trips, corruption, random
//! mutations, the transfer view from the mapping, and ingest from
//! synthetic capture folders drawn here.

use std::path::{Path, PathBuf};

use fitmirror::garment::format::{HEADER_LEN, SECTION_ENTRY_LEN, SectionEntry};
use fitmirror::garment::{
    DbError, FrameMeta, GarmentDb, GarmentMeta, GarmentWriter, Matte, OpenOptions, Preload,
    WriteOptions,
};
use fitmirror::imaging::RgbaImage;
use fitmirror::skeleton::{Intrinsics, JOINT_COUNT, Joint, JointState, Skeleton, Track};
use fitmirror::transfer::{POSE_DIM, pose_vector};

use crate::util::tempdir;

/// A standing figure 2.5 m from the camera, arms swinging with `i`.
fn skeleton_at(i: usize) -> Skeleton {
    let ph = i as f32 * 0.15;
    let mut j = [[0f32; 3]; JOINT_COUNT];
    let set = |j: &mut [[f32; 3]; JOINT_COUNT], n: Joint, p: [f32; 3]| j[n.index()] = p;
    let z = 2.5 + 0.01 * (i % 7) as f32;
    let dx = 0.02 * (ph * 0.3).sin();
    set(&mut j, Joint::HipCenter, [dx, -0.05, z]);
    set(&mut j, Joint::Spine, [dx, 0.1, z]);
    set(&mut j, Joint::ShoulderCenter, [dx, 0.45, z]);
    set(&mut j, Joint::Head, [dx, 0.62, z]);
    for (side, s) in [(-1f32, 0usize), (1.0, 1)] {
        let (sh, el, wr, ha, hip, kn, an, ft) = if s == 0 {
            (
                Joint::ShoulderLeft,
                Joint::ElbowLeft,
                Joint::WristLeft,
                Joint::HandLeft,
                Joint::HipLeft,
                Joint::KneeLeft,
                Joint::AnkleLeft,
                Joint::FootLeft,
            )
        } else {
            (
                Joint::ShoulderRight,
                Joint::ElbowRight,
                Joint::WristRight,
                Joint::HandRight,
                Joint::HipRight,
                Joint::KneeRight,
                Joint::AnkleRight,
                Joint::FootRight,
            )
        };
        let a = 0.4 * (ph + s as f32).sin();
        let x = dx + side * 0.18;
        set(&mut j, sh, [x, 0.42, z]);
        set(
            &mut j,
            el,
            [x + side * 0.25 * a.cos() * 0.5, 0.42 - 0.25 * a.cos(), z],
        );
        set(
            &mut j,
            wr,
            [x + side * 0.3 * a.sin().abs(), 0.42 - 0.5 * a.cos(), z],
        );
        set(
            &mut j,
            ha,
            [x + side * 0.32 * a.sin().abs(), 0.42 - 0.58 * a.cos(), z],
        );
        let hx = dx + side * 0.1;
        set(&mut j, hip, [hx, -0.1, z]);
        set(&mut j, kn, [hx, -0.5, z]);
        set(&mut j, an, [hx, -0.9, z]);
        set(&mut j, ft, [hx, -0.95, z - 0.1]);
    }
    let mut s = Skeleton::tracked(i as f64 * 33.3, j);
    if i % 5 == 3 {
        s.states[Joint::HandLeft.index()] = JointState::Inferred;
    }
    if i % 11 == 4 {
        s.states[Joint::FootRight.index()] = JointState::NotTracked;
        s.joints[Joint::FootRight.index()] = [0.0; 3];
    }
    s
}

fn meta(name: &str) -> GarmentMeta {
    GarmentMeta {
        name: name.into(),
        display_name: format!("Garment {name}"),
        intrinsics: Intrinsics::default(),
        matte: Matte::Blue,
        created_unix_s: 1_700_000_000,
    }
}

/// A deterministic premultiplied crop for frame `i`.
fn crop_for(i: usize) -> RgbaImage {
    let (w, h) = (7 + (i as u32 * 5) % 23, 5 + (i as u32 * 3) % 17);
    let mut img = RgbaImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let a = ((x * 37 + y * 11 + i as u32 * 7) % 256) as u8;
            let c = |v: u32| ((v % 256) * a as u32 / 255) as u8;
            img.set_pixel(x, y, [c(x * 9 + i as u32), c(y * 13), c(x + y), a]);
        }
    }
    img
}

struct Written {
    path: PathBuf,
    track: Track,
    crops: Vec<RgbaImage>,
    origins: Vec<[i32; 2]>,
}

/// Writes a small database directly (no keying): `n` frames in clips of 4.
fn write_small(dir: &Path, n: usize, pca_dims: u32) -> Written {
    let path = dir.join("small.garment");
    let mut w = GarmentWriter::create(&path, meta("small"), WriteOptions { pca_dims }, n as u32)
        .expect("create");
    let mut track = Track::default();
    let mut crops = Vec::new();
    let mut origins = Vec::new();
    let k = Intrinsics::default();
    for i in 0..n {
        let s = skeleton_at(i);
        let mut j2 = [[0f32; 2]; JOINT_COUNT];
        for (o, p) in j2.iter_mut().zip(&s.joints) {
            *o = k.project(*p).unwrap_or([0.0, 0.0]);
        }
        let crop = crop_for(i);
        let origin = [(i as i32 * 17) % 500, (i as i32 * 29) % 400];
        let clip = (i / 4) as u32;
        w.push(
            &FrameMeta {
                clip,
                index_in_clip: (i % 4) as u32,
                skeleton: s,
                joints_2d: j2,
                origin,
                source_frame: i as u32,
            },
            crop.view(),
        )
        .expect("push");
        track.push(clip, s);
        crops.push(crop);
        origins.push(origin);
    }
    w.finish().expect("finish");
    Written {
        path,
        track,
        crops,
        origins,
    }
}

fn open(p: &Path) -> Result<GarmentDb, DbError> {
    GarmentDb::open(p, &OpenOptions::default())
}

#[test]
fn writer_reader_round_trip_and_view_from_mapping() {
    let dir = tempdir();
    let w = write_small(dir.path(), 10, 4);
    let db = open(&w.path).expect("open");
    assert_eq!(db.len(), 10);
    assert_eq!(db.name(), "small");
    assert_eq!(db.display_name(), "Garment small");
    assert_eq!(db.clip_count(), 3);
    assert_eq!(db.intrinsics(), Intrinsics::default());
    assert_eq!(db.matte(), Matte::Blue);
    assert_ne!(db.id(), 0);
    let view = db.view();
    assert_eq!(view.len(), 10);
    // The view borrows the mapping and equals the features computed from the track.
    let mut pv = [0f32; POSE_DIM];
    for (i, s) in w.track.frames.iter().enumerate() {
        pose_vector(s, &mut pv);
        assert_eq!(view.pose_of(i), &pv[..], "frame {i}");
        assert_eq!(view.clip[i], w.track.clips[i]);
        assert_eq!(view.index_in_clip[i], (i % 4) as u32);
    }
    assert_eq!(db.verified_frames(), 0, "open must not check pixels");
    for i in 0..10u32 {
        let f = db.frame(i).expect("frame");
        let c = &w.crops[i as usize];
        assert_eq!((f.pixels.width, f.pixels.height), (c.width, c.height));
        assert_eq!(f.pixels.data, &c.data[..]);
        assert_eq!(f.origin, w.origins[i as usize]);
        assert_eq!(f.skeleton, w.track.frames[i as usize]);
        assert_eq!(f.clip, w.track.clips[i as usize]);
    }
    assert_eq!(db.verified_frames(), 10);
    let pca = db.pca().expect("pca payload");
    assert_eq!((pca.dim_in, pca.dim_out), (POSE_DIM, 4));
    db.verify().expect("verify");
    assert!(matches!(
        db.frame(10),
        Err(DbError::FrameOutOfRange { frame: 10, .. })
    ));
    // Residency and hints run; after preloading everything, all of it is resident.
    db.advise(&[0, 3, 9, 1000]);
    db.preload(Preload::All).unwrap();
    let res = db.resident_bytes().unwrap();
    assert!(res > 0 && res <= db.file_len(), "{res}");

    let w0 = write_small(dir.path(), 3, 0);
    let db0 = open(&w0.path).unwrap();
    assert!(db0.pca().is_none());
}

/// Returns the section entries of a file.
fn sections(bytes: &[u8]) -> Vec<SectionEntry> {
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    (0..n)
        .map(|i| SectionEntry::decode(&bytes[HEADER_LEN + i * SECTION_ENTRY_LEN..]))
        .collect()
}

fn section_of(bytes: &[u8], kind: u32) -> SectionEntry {
    sections(bytes)
        .into_iter()
        .find(|e| e.kind == kind)
        .unwrap()
}

fn with_bytes(src: &Path, dst: &Path, f: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut b = std::fs::read(src).unwrap();
    f(&mut b);
    std::fs::write(dst, &b).unwrap();
    dst.to_path_buf()
}

#[test]
fn corruption_gives_typed_errors() {
    let dir = tempdir();
    let w = write_small(dir.path(), 8, 4);
    let d = dir.path();
    let p = with_bytes(&w.path, &d.join("hdr.garment"), |b| b[40] ^= 1);
    assert!(matches!(open(&p), Err(DbError::HeaderChecksum { .. })));
    let p = with_bytes(&w.path, &d.join("tab.garment"), |b| {
        b[HEADER_LEN + 9] ^= 0x10
    });
    assert!(matches!(
        open(&p),
        Err(DbError::SectionTableChecksum { .. })
    ));
    let p = with_bytes(&w.path, &d.join("feat.garment"), |b| {
        let e = section_of(b, 2);
        b[e.offset as usize + 100] ^= 0x80;
    });
    match open(&p) {
        Err(DbError::SectionChecksum { section, .. }) => assert_eq!(section, "pose"),
        other => panic!("{other:?}"),
    }
    let p = with_bytes(&w.path, &d.join("rec.garment"), |b| {
        let e = section_of(b, 1);
        b[e.offset as usize + 512 * 3 + 20] ^= 0x01;
    });
    match open(&p) {
        Err(DbError::SectionChecksum { section, .. }) => assert_eq!(section, "frames"),
        other => panic!("{other:?}"),
    }
    // A frame's pixels: open succeeds (no pixel reads); that frame fails at first use.
    let p = with_bytes(&w.path, &d.join("px.garment"), |b| {
        let e = section_of(b, 5);
        let frames = section_of(b, 1);
        let rec = &b[frames.offset as usize + 512 * 5..];
        let off = u64::from_le_bytes(rec[32..40].try_into().unwrap());
        b[(e.offset + off) as usize + 3] ^= 0xff;
    });
    let db = open(&p).expect("pixel damage is not seen at open");
    assert!(db.frame(4).is_ok());
    assert!(matches!(
        db.frame(5),
        Err(DbError::PixelChecksum { frame: 5, .. })
    ));
    assert!(matches!(
        db.frame(5),
        Err(DbError::PixelChecksum { frame: 5, .. })
    ));
    let e = db.verify().unwrap_err();
    assert_eq!(e.frame(), Some(5));
    assert!(e.to_string().contains("frame 5"), "{e}");
    // Truncation, wrong magic, future version, trailing bytes.
    let p = with_bytes(&w.path, &d.join("trunc.garment"), |b| {
        b.truncate(b.len() - 4096)
    });
    assert!(matches!(open(&p), Err(DbError::Truncated { .. })));
    let p = with_bytes(&w.path, &d.join("tiny.garment"), |b| b.truncate(100));
    assert!(matches!(open(&p), Err(DbError::TooSmall { .. })));
    let p = with_bytes(&w.path, &d.join("magic.garment"), |b| b[0] = b'X');
    assert!(matches!(open(&p), Err(DbError::BadMagic { .. })));
    let p = d.join("png.garment");
    std::fs::write(&p, b"\x89PNG\r\n\x1a\n").unwrap();
    assert!(matches!(open(&p), Err(DbError::BadMagic { .. })));
    let p = with_bytes(&w.path, &d.join("ver.garment"), |b| b[8] = 2);
    match open(&p) {
        Err(DbError::FutureVersion { version: 2, .. }) => {}
        other => panic!("{other:?}"),
    }
    let p = with_bytes(&w.path, &d.join("trail.garment"), |b| b.push(0));
    assert!(matches!(open(&p), Err(DbError::TrailingBytes { .. })));
    let msg = open(&d.join("absent.garment")).unwrap_err().to_string();
    assert!(
        msg.contains("absent.garment") && msg.contains("open"),
        "{msg}"
    );
}

#[test]
fn file_shrinking_while_mapped_is_refused() {
    let dir = tempdir();
    let w = write_small(dir.path(), 8, 0);
    let db = open(&w.path).unwrap();
    db.frame(0).unwrap();
    let len = std::fs::metadata(&w.path).unwrap().len();
    // An in-place truncation (what the kiosk's read-only files prevent).
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&w.path)
        .unwrap();
    f.set_len(len - 8192).unwrap();
    drop(f);
    assert!(matches!(db.frame(7), Err(DbError::Shrunk { .. })));
    assert!(matches!(db.frame(0), Err(DbError::Shrunk { .. })));
    assert!(matches!(db.verify(), Err(DbError::Shrunk { .. })));
    assert!(matches!(
        db.preload(Preload::All),
        Err(DbError::Shrunk { .. })
    ));
    db.advise(&[7]);
    assert!(db.resident_bytes().is_ok());
    drop(db);
    assert!(matches!(open(&w.path), Err(DbError::Truncated { .. })));
}

#[test]
fn random_mutations_never_panic() {
    let dir = tempdir();
    let w = write_small(dir.path(), 4, 2);
    let orig = std::fs::read(&w.path).unwrap();
    let good = open(&w.path).unwrap();
    let good_pose = good.view().pose.to_vec();
    let p = dir.path().join("mut.garment");
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    // Most mutations land in the first pages (header, table, metadata)
    // where the reader's logic is; some anywhere.
    let meta_end = section_of(&orig, 5).offset as usize;
    let (mut opened, mut rejected) = (0, 0);
    for round in 0..2000 {
        let mut b = orig.clone();
        let edits = 1 + rnd() % 4;
        for _ in 0..edits {
            let r = rnd();
            match r % 8 {
                0 => {
                    let cut = (rnd() as usize) % b.len();
                    b.truncate(cut);
                }
                1 => {
                    let i = (rnd() as usize) % b.len().max(1);
                    if let Some(x) = b.get_mut(i) {
                        *x ^= 1 << (rnd() % 8);
                    }
                }
                2 | 3 => {
                    let i = (rnd() as usize) % 1024.min(b.len().max(1));
                    if let Some(x) = b.get_mut(i) {
                        *x = rnd() as u8;
                    }
                }
                _ => {
                    let i = (rnd() as usize) % meta_end.min(b.len().max(1));
                    if let Some(x) = b.get_mut(i) {
                        *x = rnd() as u8;
                    }
                }
            }
        }
        // Sometimes fix the header checksum so the deeper checks run.
        if round % 3 == 0 && b.len() >= 512 {
            let sum = xxhash_rust::xxh3::xxh3_64(&b[..504]);
            b[504..512].copy_from_slice(&sum.to_le_bytes());
        }
        std::fs::write(&p, &b).unwrap();
        match open(&p) {
            Ok(db) => {
                opened += 1;
                let verified = db.verify().is_ok();
                for i in 0..db.len() as u32 + 1 {
                    let f = db.frame(i);
                    // Whatever passes its checks is what was written.
                    if let (Ok(f), true) = (f, verified) {
                        assert_eq!(f.pixels.data, &w.crops[i as usize].data[..]);
                        assert_eq!(f.skeleton, w.track.frames[i as usize]);
                    }
                }
                assert_eq!(db.view().pose, &good_pose[..]);
                let _ = db.pca();
            }
            Err(e) => {
                rejected += 1;
                assert!(e.to_string().contains("mut.garment"), "{e}");
            }
        }
    }
    // Mutations in zero padding are harmless and open; the rest is refused.
    assert!(
        rejected > 800 && opened > 50,
        "{opened} opened, {rejected} rejected"
    );
}
