//! A folder of images as a camera: its PNG and JPEG files, in name order,
//! published as they are (no re-encoding). A side camera streams them at
//! `--fps`, stamped with the wall clock; an overhead camera takes the next
//! one on each `Capture`, stamped with the conductor's capture time, with its depth image if the folder
//! has a `depth/` subfolder holding a 16-bit PNG of the same name.

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use pwf_protocol::messages::{Command, CommandReply, Image, ImageEncoding};
use pwf_protocol::time;

use super::{asked_capture, captured, Asked, CameraArgs, CameraRole, Streams, CAPTURE_NS};
use pwf_agent::{serve_free_running, Agent, BoxError, Goals, OnCommand, StatusOnly};

/// The folder's images, in order, and where the next one is.
pub(super) struct Images {
    dir: PathBuf,
    files: Vec<PathBuf>,
    depth_dir: Option<PathBuf>,
    next: usize,
    repeat: bool,
}

impl Images {
    /// Lists `dir`'s images; a folder without any is an error.
    pub(super) fn open(dir: &Path, repeat: bool) -> Result<Self> {
        let entries =
            std::fs::read_dir(dir).with_context(|| format!("reading folder {}", dir.display()))?;
        let mut files = Vec::new();
        for entry in entries {
            let path = entry?.path();
            let extension = path
                .extension()
                .and_then(|e| e.to_str())
                .map(str::to_ascii_lowercase);
            if matches!(extension.as_deref(), Some("png" | "jpg" | "jpeg")) && path.is_file() {
                files.push(path);
            }
        }
        if files.is_empty() {
            bail!("{}: no PNG or JPEG images in the folder", dir.display());
        }
        files.sort();
        let depth_dir = Some(dir.join("depth")).filter(|d| d.is_dir());
        let images = Self {
            dir: dir.to_owned(),
            files,
            depth_dir,
            next: 0,
            repeat,
        };
        // Every image and its depth pair must be there and readable now,
        // not found wanting in the middle of a run.
        for file in &images.files {
            load(file, String::new())?;
            if let Some(depth) = images.depth_of(file) {
                load(&depth, String::new())
                    .with_context(|| format!("{} has no depth image", file.display()))?;
            }
        }
        Ok(images)
    }

    /// Whether the folder has depth images.
    pub(super) fn has_depth(&self) -> bool {
        self.depth_dir.is_some()
    }

    /// The next image file, or `None` once all are taken (without `repeat`).
    fn take(&mut self) -> Option<PathBuf> {
        if self.next == self.files.len() {
            if !self.repeat {
                return None;
            }
            self.next = 0;
        }
        self.next += 1;
        Some(self.files[self.next - 1].clone())
    }

    /// The depth image paired with colour image `color`: the same name,
    /// as a PNG, in `depth/`.
    fn depth_of(&self, color: &Path) -> Option<PathBuf> {
        let stem = color.file_stem()?.to_string_lossy();
        Some(self.depth_dir.as_ref()?.join(format!("{stem}.png")))
    }
}

/// Reads an image file as a frame, its encoding and size from its header.
fn load(path: &Path, frame_id: String) -> Result<Image> {
    let data = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let encoding = match image::guess_format(&data) {
        Ok(image::ImageFormat::Png) => ImageEncoding::Png,
        Ok(image::ImageFormat::Jpeg) => ImageEncoding::Jpeg,
        _ => bail!("{}: not a PNG or JPEG file", path.display()),
    };
    let (width, height) = image::ImageReader::new(Cursor::new(&data))
        .with_guessed_format()?
        .into_dimensions()
        .with_context(|| format!("reading the header of {}", path.display()))?;
    Ok(Image {
        width,
        height,
        encoding,
        frame_id,
        data,
    })
}

/// Serves the folder as `args.role` says until SIGINT/SIGTERM.
pub(super) async fn serve(
    agent: &Agent,
    args: &CameraArgs,
    streams: Streams,
    images: Images,
) -> Result<()> {
    agent.calibrate("images", images.files.len());
    let first = load(&images.files[0], String::new())?;
    agent.calibrate("width_px", first.width);
    agent.calibrate("height_px", first.height);
    let mut camera = FolderCamera {
        color_id: format!("{}_color", args.name),
        depth_id: format!("{}_depth", args.name),
        streams,
        images,
        goals: Goals::default(),
    };
    match args.role {
        CameraRole::Overhead => {
            Ok(
                serve_free_running(agent, std::future::pending::<Result<()>>(), &mut camera)
                    .await?,
            )
        }
        CameraRole::Side | CameraRole::KnifeWrist | CameraRole::TongsWrist => {
            Ok(serve_free_running(agent, camera.stream(args.fps), &mut StatusOnly).await?)
        }
    }
}

struct FolderCamera {
    color_id: String,
    depth_id: String,
    streams: Streams,
    images: Images,
    goals: Goals,
}

impl FolderCamera {
    /// Publishes the next image (and its depth) as captured at `t_ns`;
    /// `false` once the folder is used up. Both are read before either is
    /// published, so a failure publishes nothing.
    async fn publish_next(&mut self, t_ns: i64) -> Result<bool> {
        let Some(path) = self.images.take() else {
            return Ok(false);
        };
        let color = load(&path, self.color_id.clone())?;
        let depth = match (&self.streams.depth, self.images.depth_of(&path)) {
            (Some(_), Some(depth_path)) => Some(load(&depth_path, self.depth_id.clone())?),
            _ => None,
        };
        self.streams.color.publish(t_ns, &color).await?;
        if let (Some(stream), Some(depth)) = (&self.streams.depth, depth) {
            stream.publish(t_ns, &depth).await?;
        }
        Ok(true)
    }

    /// Streams the images at `fps`, frame `k` due `k / fps` s after the
    /// first, until the folder is used up.
    async fn stream(mut self, fps: u32) -> Result<()> {
        let started = tokio::time::Instant::now();
        for frame in 0u64.. {
            let due = Duration::from_nanos(frame * 1_000_000_000 / u64::from(fps));
            tokio::time::sleep_until(started + due).await;
            if !self.publish_next(time::now_ns()).await? {
                break;
            }
        }
        tracing::info!("{}: all images sent", self.images.dir.display());
        Ok(())
    }
}

impl OnCommand for FolderCamera {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply, BoxError> {
        let Asked { t_ns, goal, .. } = match asked_capture(command) {
            Ok(capture) => capture,
            Err(why) => return Ok(CommandReply::refused(why)),
        };
        // Stamped with the conductor's capture time, as a simulated camera
        // does: the analyzer finds a trial's images in its capture window.
        if !self.publish_next(t_ns).await? {
            return Ok(CommandReply::refused(format!(
                "all {} images of {} are taken",
                self.images.files.len(),
                self.images.dir.display()
            )));
        }
        Ok(captured(&goal, t_ns + CAPTURE_NS))
    }

    fn goals(&mut self) -> Option<&mut Goals> {
        Some(&mut self.goals)
    }
}
