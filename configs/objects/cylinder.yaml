# An upright cylinder; a high push can topple it. Frame: origin at the centre, z along the axis.
name: cylinder
shape: cylinder
radius: 0.035
height: 0.10
mass: 0.30
color: [0.12, 0.62, 0.20]
calibration:                # what was measured of this object, for the tracker (tracker/settings.py)
  centre_of_mass: [0.0007, -0.0049, 0.0]  # metres from the geometric centre, object frame: where its mass
                            # centre lies, which sets its spin under a push; the tracker's simulated spin uses it
  source: >-
    fitted on 2026-12-16 from video-only tracks of 40 development pushes (pushtrack record, seeds 102 and
    103), never from ground truth: each tilted step in contact simulated in the virtual world for 116
    candidate centres of mass, the minimum across the axis of a quadratic fitted to how far each lands from
    the next tracked pose; along the axis the fit is flat, so 0 (docs/track.md, "The cylinder's centre of mass")
