//! Which overhead image belongs to which trial: the frame captured within
//! the trial's `capture_before` action, as the conductor's events bracket
//! it. The evaluation picks a recorded trial's image this way, and the live
//! analyzer pairs the embeddings of each image it sees with the trial they
//! describe, whichever of the image and the events arrives first.

use std::collections::{BTreeMap, VecDeque};

use pwf_protocol::messages::{Action, Event, EventKind, Trial};

/// Trials whose window is kept while no image has come for it: enough for
/// any sensible delay between a camera and the conductor.
const WINDOWS_KEPT: usize = 64;

/// Images kept while no window has come for them.
const IMAGES_KEPT: usize = 32;

/// One trial's `capture_before` window, rig clock.
#[derive(Debug, Clone)]
struct Window {
    trial: Trial,
    start_ns: i64,
    end_ns: Option<i64>,
}

impl Window {
    fn contains(&self, t_ns: i64) -> bool {
        self.end_ns
            .is_some_and(|end| (self.start_ns..=end).contains(&t_ns))
    }
}

/// The `capture_before` windows of the trials seen so far.
#[derive(Debug, Default)]
pub struct CaptureWindows {
    /// By trial id.
    windows: BTreeMap<String, Window>,
}

impl CaptureWindows {
    /// Takes a conductor event captured at `t_ns`; returns the id of the
    /// trial whose window it closed, if it closed one.
    pub fn event(&mut self, t_ns: i64, event: &Event) -> Option<String> {
        let (Some(trial), Some(Action::CaptureBefore)) = (&event.trial, event.action) else {
            return None;
        };
        match event.kind {
            EventKind::ActionStart => {
                self.windows.insert(
                    trial.id.clone(),
                    Window {
                        trial: trial.clone(),
                        start_ns: t_ns,
                        end_ns: None,
                    },
                );
                None
            }
            EventKind::ActionEnd => {
                let window = self.windows.get_mut(&trial.id)?;
                window.end_ns = Some(t_ns);
                Some(trial.id.clone())
            }
            _ => None,
        }
    }

    /// A trial's window, or why there is none.
    pub fn window(&self, trial_id: &str) -> Result<(i64, i64), String> {
        let window = self
            .windows
            .get(trial_id)
            .ok_or("no capture_before events")?;
        let end = window.end_ns.ok_or("capture_before never ended")?;
        Ok((window.start_ns, end))
    }

    /// The trial whose closed window contains `t_ns`.
    fn trial_at(&self, t_ns: i64) -> Option<&Trial> {
        self.windows
            .values()
            .find(|w| w.contains(t_ns))
            .map(|w| &w.trial)
    }

    fn remove(&mut self, trial_id: &str) {
        self.windows.remove(trial_id);
    }

    /// Forgets the oldest windows beyond `keep`; returns their trial ids.
    fn forget_beyond(&mut self, keep: usize) -> Vec<String> {
        let mut by_age: Vec<(i64, String)> = self
            .windows
            .iter()
            .map(|(id, w)| (w.start_ns, id.clone()))
            .collect();
        by_age.sort();
        let excess = by_age.len().saturating_sub(keep);
        by_age
            .into_iter()
            .take(excess)
            .map(|(_, id)| {
                self.windows.remove(&id);
                id
            })
            .collect()
    }
}

/// Pairs images (or what was computed from them, `T`) with their trials
/// live: each trial gets the first image inside its window, once.
#[derive(Debug)]
pub struct Pairing<T> {
    windows: CaptureWindows,
    /// Images no window has claimed yet, oldest first, with capture time.
    images: VecDeque<(i64, T)>,
}

impl<T> Default for Pairing<T> {
    fn default() -> Self {
        Self {
            windows: CaptureWindows::default(),
            images: VecDeque::new(),
        }
    }
}

/// What [`Pairing`] found after a new event or image.
#[derive(Debug)]
pub struct Paired<T> {
    /// Trials and their images.
    pub pairs: Vec<(Trial, T)>,
    /// Trials given up on: their window was kept as long as allowed and no
    /// image came.
    pub unmatched: Vec<String>,
}

impl<T> Pairing<T> {
    /// Takes a conductor event.
    pub fn event(&mut self, t_ns: i64, event: &Event) -> Paired<T> {
        let mut pairs = Vec::new();
        if let Some(id) = self.windows.event(t_ns, event) {
            let (start, end) = self.windows.window(&id).expect("just closed");
            if let Some(i) = self
                .images
                .iter()
                .position(|(t, _)| (start..=end).contains(t))
            {
                let (_, image) = self.images.remove(i).expect("found");
                let trial = self.windows.windows[&id].trial.clone();
                self.windows.remove(&id);
                pairs.push((trial, image));
            }
        }
        Paired {
            pairs,
            unmatched: self.windows.forget_beyond(WINDOWS_KEPT),
        }
    }

    /// Takes an image captured at `t_ns`.
    pub fn image(&mut self, t_ns: i64, image: T) -> Paired<T> {
        let mut pairs = Vec::new();
        match self.windows.trial_at(t_ns).cloned() {
            Some(trial) => {
                self.windows.remove(&trial.id);
                pairs.push((trial, image));
            }
            None => {
                self.images.push_back((t_ns, image));
                if self.images.len() > IMAGES_KEPT {
                    self.images.pop_front();
                }
            }
        }
        Paired {
            pairs,
            unmatched: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trial::tests::trial;

    fn event(id: &str, kind: EventKind, action: Action) -> Event {
        Event {
            kind,
            trial: Some(trial(id)),
            action: Some(action),
            detail: None,
        }
    }

    fn ids(paired: &Paired<&'static str>) -> Vec<(String, &'static str)> {
        paired
            .pairs
            .iter()
            .map(|(t, image)| (t.id.clone(), *image))
            .collect()
    }

    #[test]
    fn an_image_meets_its_trial_whichever_arrives_first() {
        let mut pairing = Pairing::default();
        let start = |id| event(id, EventKind::ActionStart, Action::CaptureBefore);
        let end = |id| event(id, EventKind::ActionEnd, Action::CaptureBefore);
        // Events first, then the image.
        assert!(ids(&pairing.event(100, &start("a"))).is_empty());
        assert!(ids(&pairing.event(200, &end("a"))).is_empty());
        assert_eq!(
            ids(&pairing.image(150, "a-frame")),
            [("a".into(), "a-frame")]
        );
        // Image first (its events were delayed), an unrelated image too.
        assert!(ids(&pairing.image(50, "stray")).is_empty());
        assert!(ids(&pairing.image(350, "b-frame")).is_empty());
        assert!(ids(&pairing.event(300, &start("b"))).is_empty());
        assert_eq!(
            ids(&pairing.event(400, &end("b"))),
            [("b".into(), "b-frame")]
        );
        // Other actions' events and a second image of a paired trial change
        // nothing.
        assert!(
            ids(&pairing.event(410, &event("b", EventKind::ActionStart, Action::Push))).is_empty()
        );
        assert!(ids(&pairing.image(390, "late")).is_empty());
    }

    #[test]
    fn trials_without_an_image_are_given_up_and_named() {
        let mut pairing: Pairing<&str> = Pairing::default();
        let mut unmatched = Vec::new();
        for i in 0..(WINDOWS_KEPT as i64 + 2) {
            let id = format!("t{i}");
            let start = event(&id, EventKind::ActionStart, Action::CaptureBefore);
            unmatched.extend(pairing.event(i * 10, &start).unmatched);
        }
        assert_eq!(unmatched, ["t0", "t1"]);
        let windows = CaptureWindows::default();
        assert_eq!(windows.window("x").unwrap_err(), "no capture_before events");
    }
}
