# rpfd profile: the simulated world (the embedded default of `rpfd run`).
#
# A Dingo-D with the paper's low camera (0.19 m, looking up 17.5 deg) follows the target
# (sim.people[0]) for sim.duration_s while two other people cross its path; the robot is the
# mock driver, the camera the harness's simulated pose detector (perception is bypassed).
# Runs on a simulated clock, faster than real time (`rpfd run --realtime` for wall-clock speed),
# writes an MCAP log to logs/ and prints the summary (distance error, lost time, identity
# switches, minimum distance).
#
# Every key of the profile is listed: keys set here are live, the others are commented out
# with their default (uncomment to change). Each key's meaning follows it; `rpfd profile --doc`
# prints the same. Validate with `rpfd profile configs/sim.yaml`.

name: sim  # profile name, logged with every run

# camera:  # Pinhole intrinsics and the camera body's pose in base_link (REP-103).
#   width: 640  # image width, px
#   height: 480  # image height, px
#   fx: 380.0  # focal length x, px
#   fy: 380.0  # focal length y, px
#   cx: 320.0  # principal point x, px
#   cy: 240.0  # principal point y, px
#   position: [0.0, 0.0, 0.19]  # camera optical centre in base_link, m (x forward, y left, z up)
#   roll_deg: 0.0  # roll of the camera body, deg
#   pitch_deg: -17.5  # pitch, deg; > 0 looks down (Dingo: about -17.5, up)
#   yaw_deg: 0.0  # yaw, deg

# tracker:  # Tracking (people location, UKF, association) parameters.
#   method: visible-joint  # tracking method: the paper's visible-joint tracker or the single-joint baseline
#   joints:  # joint observations (paper III-A)
#     min_confidence: 0.3  # keypoint confidence below which a keypoint is not seen
#     border_margin_px: 3.0  # keypoints / box edges closer than this to the image border are rejected (cut by the border)
#     pair_max_dv_frac: 0.25  # a left/right pair whose v differ by more than this fraction of the box height keeps the side with higher confidence only (one side is a mis-detection)
#     sigma_px: [3.0, 3.0, 3.0, 3.0]  # pixel noise std of neck, hip, knee, ankle keypoints, constant part, px
#     sigma_rel: 0.012  # shoulder keypoint pixel noise std per px of box height (detector error scales with size)
#     sigma_rel_factor: [1.0, 1.35, 1.1, 1.13]  # sigma_rel of neck, hip, knee, ankle relative to the shoulders': COCO's per-keypoint annotation spreads (OKS sigmas .079 / .107 / .087 / .089): hips are hardest to place
#     sigma_height_m: [0.03, 0.03, 0.04, 0.05]  # std of the joint's height about its prior (posture, sway; ankle: up to 10 cm swing), m
#     sigma_horizontal_m: [0.06, 0.05, 0.06, 0.08]  # std of the joint's horizontal offset from the person location (lean, stride), m
#     single_side_extra_m: 0.12  # extra lateral std when u comes from one side of a pair only and the box is cut, m
#     use_box_bottom: true  # use the box bottom edge as a sole-on-ground cue (Hoiem 2008)
#     bottom_sigma_px: 3.0  # pixel noise std of the box bottom edge, constant part, px
#     box_sigma_rel: 0.025  # box top/bottom edge noise std per px of box height
#     bottom_toward_camera_m: 0.0  # the box bottom is the nearest sole point, this far nearer the camera than the person location, m. Physically 0.1..0.45 m (toes; in a stride the leading or trailing foot), but with a 0.19 m camera the simulated sequences are best with 0 (the spread goes into bottom_sigma_horizontal_m); with a chest-height camera 0.1 is better (chest-close ALE 0.031 m instead of 0.059 m)
#     bottom_sigma_horizontal_m: 0.12  # horizontal std of that sole point, m
#     bottom_offset_px: 0.0  # the detector's box bottom lies this far below the sole's pixel, px
#     bottom_sigma_height_m: 0.03  # height std of the lowest sole point, m
#     bottom_max_below_ankle_frac: 0.2  # the box bottom is a ground cue only when it lies within this fraction of the box height below the lowest confident ankle (otherwise legs are occluded or the box is wrong)
#     use_box_top: true  # use the box top edge (head top, at stature) when the border does not cut it
#     top_sigma_px: 3.0  # pixel noise std of the box top edge, constant part, px
#     top_sigma_height_m: 0.04  # height std of the head top about stature, m
#     use_box_width: true  # use the box width as a range cue, w = fx * M_W / z (eq. 6)
#     width_rel_sigma: 0.15  # relative std of the box width about fx * M_W / z (arm swing, pose)
#     width_ref_height_frac: 0.7  # height, as a fraction of stature, of the body point whose depth z scales w (the widest part, arms and shoulders)
#   prior:  # per-person prior model M_J (eq. 2)
#     stature_default_m: 1.7  # stature assumed before a person is seen whole, m
#     stature_sigma_m: 0.15  # std of the stature prior, m: weak (adults spread ~0.1 m) so that the data, not the prior, set the scale once close views of the sole have been seen
#     stature_bounds_m: [1.0, 2.15]  # bounds of the fitted stature, m
#     ratios: [0.82, 0.53, 0.285, 0.04]  # anthropometric neck, hip, knee, ankle heights as fractions of stature (weak prior)
#     ratio_sigma: 0.02  # std of each height ratio about its prior, of stature
#     width_default_m: 0.56  # person width M_W before a fit, m (public code 0.56)
#     width_sigma_m: 0.1  # std of the person width prior, m
#     width_bounds_m: [0.25, 1.2]  # bounds of the fitted person width, m
#     window: 60  # frames (sole + >= 2 joints seen) kept per person for the fit
#     window_bands_m: [1.0, 2.0, 3.5]  # range band edges of the fit window, m: each band keeps window / n_bands frames, so the close views (steep sole ray: they fix the scale with a low camera) are not forgotten
#     fit_frames: 16  # frames of the window used by one fit, spread over the bands, newest included (bounds its cost)
#     min_frames: 5  # such frames needed before the first fit
#     refit_every: 10  # refit after this many new such frames (the gap doubles after each refit, up to 16x)
#     loss: soft_l1  # robust loss of the fit
#     loss_scale: 2.0  # residual (in noise std) where the robust loss bends
#     max_nfev: 60  # maximum function evaluations of one fit
#     max_fits_per_frame: 1  # prior fits run per frame at most (others wait): bounds latency
#     fit_interval_frames: 4  # frames between two fits, all people together (a fit costs a few ms): with many people the fits queue, first fits first, instead of landing on most frames
#     recenter: true  # after a refit scale the track's range by the change of the model's scale (and widen its std)
#     average_fits: true  # the person's model is the inverse-variance mean of all their fits, not the latest alone
#     depth_views: true  # a view whose range the depth scan measured (the person's legs, tracker.legs) joins the fit window without the sole: the range fixes the scale, so a person never seen whole (feet below the image at following distance) still gets their own model
#     depth_view_min_cues: 2  # such a view needs at least this many of neck, hip, knee, head top seen
#   ukf:  # UKF per person (paper III-C)
#     accel_std: 1.0  # white-acceleration std of the constant-velocity model, m/s^2
#     max_speed: 3.0  # person speeds above this are clamped, m/s
#     init_vel_std: 0.8  # initial velocity std, m/s
#     init_pos_min_std: 0.05  # lower bound of the initial position std, m
#     alpha: 0.5  # Merwe sigma-point spread alpha
#     beta: 2.0  # Merwe beta (2 is optimal for Gaussians)
#     kappa: 0.0  # Merwe kappa
#     gate_prob: 0.999  # per-cue Mahalanobis gate: chi-square probability; cues outside are rejected
#     max_dt: 1.0  # a larger time step is clamped (dropped frames), s
#   association:  # association (eq. 6-7)
#     edge_sigma_px: 6.0  # pixel std of a box side edge about its expectation
#     edge_rel_sigma: 0.1  # extra edge std as a fraction of the expected width
#     bottom_sigma_px: 8.0  # pixel std of the box bottom / top about the projected sole / head top
#     gate_prob: 0.9999  # chi-square probability of the association gate
#     use_bottom: true  # also compare the box bottom with the projected ground point
#     use_top: true  # also compare the box top with the projected head top (stature)
#     use_joint_rows: true  # also compare the visible joints' image rows with the track's predicted rows (its prior heights): tells a person crossing close in front, box cut at top and bottom, from the far person behind
#     birth_iou: 0.3  # an unmatched detection overlapping a track's box above this IoU spawns no track
#     birth_min_dist_m: 0.35  # an unmatched detection located closer than this to a track spawns no track, m
#     min_score: 0.2  # detections with a lower score are ignored ...
#     depth_min_score: 0.15  # ... unless their score is at least this and the depth scan shows legs under their box (tracker.legs): a person close in front, seen from behind or cut by the border, scores low (0.15-0.2 measured at 1.2 m from behind)
#   lifecycle:  # track birth / deletion
#     confirm_hits: 3  # hits needed before a track is confirmed
#     coast_s: 1.5  # a confirmed track unseen (occluded, missed by the detector, out of view) is kept for less than this, predicted with its covariance growing, and re-associated under its id when the person re-appears near the prediction; unseen this long, it is deleted, s
#     tentative_max_misses: 2  # a tentative track is deleted after this many consecutive misses
#     max_pos_std_m: 1.5  # a track whose position std exceeds this is deleted, m
#     merge_dist_m: 0.25  # two tracks closer than this ...
#     merge_frames: 5  # ... for this many frames in a row: the younger is deleted
#     max_range_m: 15.0  # detections located beyond this range spawn no track, m
#   single_joint:  # single-joint baseline
#     use_ankle: false  # also use the ankle, taken on the ground (h = 0), when it is seen; off by default: with a 0.19 m camera the ankle bone (~7 cm up) read as h = 0 biases range by ~+50 %
#     r_px2: 100.0  # measurement variance per pixel coordinate, px^2
#     neck_height_default_m: 1.4  # initial neck height (public code 1.4), m
#     neck_height_std_m: 0.15  # initial neck height std, m
#     height_process_std: 0.01  # random-walk std of the neck height per sqrt(s), m
#     gate_px: 80.0  # association gate on the neck pixel distance, px
#   legs:  # Close-range path: locate tracks from the leg cluster of the frame's depth scan (when it has one).
#     enabled: true  # use the frame's leg-height depth scan when there is one (perception.legs)
#     max_range_m: 4.0  # tracks predicted farther than this are not looked for in the scan, m (the fix's noise grows as range^2, depth_sigma_rel)
#     radius_m: 0.35  # cluster radius around the (moving) centre, m: half a stride plus a leg's width
#     clear_m: 0.25  # isolation ring beyond radius_m: legs stand free, a wall or furniture does not, m
#     max_ring_frac: 0.5  # the cluster is rejected if its isolation ring holds more than this share of its points
#     min_points: 4  # fewest scan points (bearing bins) a cluster needs
#     box_margin: 0.1  # a track matched to a detection looks for its legs only among the scan points under that detection's box, widened by this fraction of its width on each side (two people side by side are two clusters, not one between them)
#     iterations: 4  # mean-shift steps from the predicted position
#     range_quantile: 0.75  # the fix's range is this quantile of the cluster points' ranges: the scan keeps each bearing's nearest surface at any height, so the cluster's mean lies 0.07 m (standing) to 0.2 m (walking, side-on) in front of the person, its far part ~0.05-0.1 m in every pose
#     surface_offset_m: 0.08  # the person's ground point lies this much farther along the line of sight than the range_quantile of their legs' surface from 1.5 m on, where the band shows thighs and hips (a thigh's edge, the back leg's hip), m
#     surface_offset_near_m: 0.04  # the same at 0.5 m, where the low camera sees only shins and knees (0.66 of a shin's ~0.055 m radius); linear in range between 0.5 and 1.5 m, m
#     sigma_m: 0.08  # std of the cluster centre about the person's ground point (stride, leg shape), m
#     depth_sigma_rel: 0.01  # stereo depth error std per m^2 of range (RealSense D435: ~1 % at 1 m, as range^2)
#   obstacles:  # Depth stop's input: what the frame's leg-height depth scan shows near the robot that no track owns.
#     enabled: true  # hand the controller the scan's clusters that no track owns (when the frame has a scan: perception.legs), so that it stops before them (controller.depth_stop)
#     max_range_m: 2.0  # scan points farther than this from the robot are not obstacles, m (the depth stop needs only its braking distance and a margin)
#     join_m: 0.15  # neighbouring scan points (in bearing) closer than this belong to one cluster, m
#     min_points: 2  # fewest scan points (bearing bins) a cluster needs: fewer are taken for depth noise
#     legs_width_m: 0.45  # a cluster no wider than this is labelled legs (logging, docs), wider ones surface, m; both stop the robot alike
#     own_radius_m: 0.45  # a cluster whose nearest point lies within this of a track's position belongs to that track (the person's legs: half a stride, a leg's width and the depth surface), m; the target's own legs never stop the follow
#     own_sigmas: 2.0  # the ownership radius grows by this many standard deviations of the track's position along the line of sight (an uncertain track owns a wider ring)
#     own_max_m: 1.0  # cap of the ownership radius, m (a long-unseen track must not hide a passer-by)
#     match_m: 0.3  # a legs obstacle is the same as the previous scan's whose centroid lies within this (odom), m: its velocity is the centroid's motion (a walker at 2 m/s moves 0.13 m a frame at 15 frames/s)
#     max_speed_mps: 2.5  # obstacle speeds are capped at this, m/s
#     hold_s: 0.5  # a frame that should have had a scan but came without its depth image keeps the last scan's obstacles this long (the controller moves them on at their velocity), s; 0 = a missing depth frame clears them, as if the path were free

# perception:  # Perception: detector backend, model cache and appearance features.
#   detector: movenet  # detector backend by name: built-in movenet | onnx-topdown, or a plug-in registered under the entry point group rpfd.detectors
#   models_dir: null  # model cache; None = $RPFD_MODELS_DIR, else $XDG_CACHE_HOME/rpfd/models (~/.cache/rpfd/models)
#   runtime: openvino  # inference runtime of the ONNX models: openvino (measured ~1.4x faster than onnxruntime on MoveNet at f32, same outputs) or onnxruntime
#   precision: bf16  # openvino inference precision: f32 = the model's own results; bf16 = ~2x faster on CPUs with AMX/AVX512-BF16 (joints move ~1 % of the box height, a few more/fewer weak detections; f32 where the CPU has no bf16)
#   threads: 2  # inference threads (one per core is best)
#   spin_threads: false  # let ONNX Runtime's threads busy-wait between ops: a little faster on an idle CPU, much slower (and CPU-hungry) when tracking/control/logging share the cores
#   min_keypoint_score: 0.2  # joints below this confidence come out as [0, 0, 0] (not seen)
#   border_margin_px: 4.0  # joints placed outside the image, in the square padding or within this many px of the border come out as [0, 0, 0]: the model guesses there, it does not see
#   movenet:  # movenet backend
#     model: movenet-multipose  # model name in the models dir (see `rpfd models list`)
#     input_size: 256  # square network input, px, multiple of 32; the frame is padded to a square then resized. 192 is faster, loses small/far people; 320 finds more, costs ~1.6x
#     min_person_score: 0.15  # drop people whose MoveNet person score is lower (small/far people score 0.15-0.3, near ones 0.4-0.8)
#     nms_iou: 0.6  # suppress a person box overlapping a better one by more IoU
#     square_input: true  # pad the frame to an input_size square (MoveNet's usual input); false = pad only to the next multiple of 32: 256x160 instead of 256x256 for 16:9 (0.69x the inference measured), 256x192 for 4:3 (0.74x); the same people and joints (0.3-0.8 % of the box height apart), person scores ~0.01 lower, so people at the score threshold (far, small) drop out
#   onnx_topdown:  # onnx-topdown backend
#     detector_model: null  # person-detector ONNX path (absolute, or relative to the models dir)
#     pose_model: null  # top-down pose ONNX path (absolute, or relative to the models dir)
#     detector_input: null  # detector input (width, height), px; None = read from the model
#     pose_input: null  # pose input (width, height), px; None = read from the model
#     min_person_score: 0.3  # drop person boxes with a lower objectness x class score
#     nms_iou: 0.5  # IoU of non-maximum suppression of person boxes
#     person_class: 0  # class index of 'person' in the detector's output
#     box_padding: 1.25  # person box scale before cropping for the pose model
#     mean: [123.675, 116.28, 103.53]  # pose input mean, RGB (ImageNet)
#     std: [58.395, 57.12, 57.375]  # pose input std, RGB (ImageNet)
#     simcc_split_ratio: 2.0  # SimCC bins per input pixel (RTMPose: 2.0)
#   appearance:  # appearance features
#     backend: hsv  # hsv = colour histograms (default, measured better on vtest.avi and ~20x cheaper); mobilenet = MobileNetV2 ImageNet embedding of the person box (needs the weights from `rpfd models fetch` and torch); hsv+mobilenet = both concatenated; none = no feature
#     hue_bins: 16  # hue bins of the H-S histogram
#     sat_bins: 4  # saturation bins of the H-S histogram
#     gray_bins: 4  # value bins for low-saturation (grey) pixels, whose hue is noise
#     min_saturation: 40  # pixels below this saturation count as grey
#     min_region_px: 40  # a region with fewer pixels contributes zeros (unseen)
#     cnn_input: [64, 128]  # mobilenet crop size (width, height), px
#     threads: 1  # torch threads of the mobilenet backend
#   legs:  # Close-range path: the depth camera's view at leg height, used when the target is close or lost near the robot.
#     enabled: false  # make a leg-height depth scan from the depth stream (needs depth: source.realsense.depth, or the simulated pixel world) and let the tracker locate close people from it
#     active_range_m: 4.0  # the scan is made only while the target's estimate is nearer than this, or it was lost less than lost_hold_s ago nearer than this (the cost is spent only then): up to max_range_m the measured range of the legs also fixes the person's scale (tracker.prior.depth_views)
#     lost_hold_s: 3.0  # see active_range_m, s
#     scan_while_moving: false  # also make the scan on every frame while the robot moves (its odometry between the last two frames faster than 0.02 m/s), wherever the target is, and while the last scan showed an obstacle (a robot the depth stop has stopped keeps looking at what stopped it): the controller's depth stop (controller.depth_stop) needs it to see what is in the robot's path (~1.5 ms a frame)
#     min_height_m: 0.08  # lowest point of the leg band above the ground, m (below: the floor, its depth noise)
#     max_height_m: 1.0  # highest point of the leg band, m (about the hips: at 0.5-1 m the camera sees no higher)
#     max_range_m: 4.0  # reach of the scan on the ground, m (stereo depth error grows as range squared: a D435's ~2 % at 4 m, 8 cm, still fixes a person's scale better than a low camera's image rows there)
#     bin_deg: 0.5  # bearing bin of the scan, deg
#     step_px: null  # use every step_px-th depth pixel in u and v (cost ~ 1/step^2); null = the pixels one bearing bin apart (fx * bin_deg in rad: 5 px at 640x480, 8 at 1280x720)
#     support: 3  # a bin's range is its support-th nearest pixel: fewer pixels nearer are taken for flying pixels at depth edges

# identification:  # Identification: target choice, online appearance model, re-identification.
#   selection:  # How the person to follow is chosen when there is none (state ``initial``).
#     auto: true  # pick the nearest confirmed person ahead by itself; false = wait for an explicit choice (frame target index, --target-id, select(), gesture)
#     cone_half_angle_deg: 20.0  # automatic choice: |bearing| of the person in base_link must be below this, deg
#     min_range_m: 0.3  # automatic choice: nearest allowed range, m
#     max_range_m: 4.0  # automatic choice: farthest allowed range, m
#     min_hits: 3  # automatic choice: the track must have been associated on at least this many frames
#     stable_frames: 3  # automatic choice: the same person must be the nearest in the cone on this many consecutive frames before being chosen (avoids grabbing a passer-by)
#   gesture:  # Choosing (or switching to) the person who holds a wrist above the head.
#     enabled: true  # watch the keypoints of every confirmed person for the gesture
#     hold_s: 1.0  # the wrist must stay above the head this long, s
#     min_keypoint_conf: 0.3  # keypoints below this confidence are ignored
#     margin_frac: 0.05  # the wrist must be above the highest head keypoint (nose/eyes/ears) by this fraction of the box height
#     max_gap_s: 0.3  # the gesture may be unseen this long (keypoint dropout) without restarting the hold, s
#     can_switch: true  # a gesture by another person while a target is followed makes that person the target
#   appearance:  # Online ridge-regression classifier of the target against the other people in view.
#     ridge_lambda: 0.1  # ridge regularisation lambda of (X^T X + lambda I) w = X^T y
#     short_term: 32  # short-term memory: newest samples kept per class (FIFO)
#     long_term: 256  # long-term memory per class: samples evicted from the short-term memory kept by reservoir sampling (a uniform sample of the whole history)
#     initial_samples: 5  # target samples to collect in state 'training' before the classifier is trusted
#     learn_min_confidence: 0.6  # learn from a frame only when the target confidence is at least this
#     max_overlap: 0.0  # never learn from a frame where the target's box overlaps another person's box by more than this fraction of the smaller box (0 = any overlap blocks learning)
#     max_dim: 128  # appearance vectors longer than this are reduced to this many values by a fixed seeded random projection (Johnson-Lindenstrauss), so a frame costs O(max_dim^2) whatever the embedding
#     refresh_every: 200  # rank-k updates between two exact re-solves of the ridge system (numerical hygiene)
#     seed: 0  # seed of the long-term reservoir sampling (runs are reproducible)
#     part_aware: true  # one classifier per body region (the detections' parts: torso, legs), a view scored on the regions it shows and the model knows (a head-cut or legs-only view is judged on what it shows); false = the whole vector as one (features without parts always are)
#   reid:  # States and hysteresis: when the target is considered lost and when a candidate is accepted.
#     lost_below: 0.35  # tracking -> re-identifying when the smoothed target confidence falls below this
#     accept_above: 0.6  # a re-identification candidate counts a frame when its confidence is above this
#     accept_frames: 5  # a candidate is accepted after this many consecutive frames above accept_above
#     accept_frames_gated: 2  # as accept_frames, for a candidate that appears inside the motion gate of the lost target's predicted position (motion and appearance agree)
#     strong_above: 0.7  # a candidate whose confidence stays above this is accepted after accept_frames_strong frames wherever it appears (a re-entry far from where the target left)
#     accept_frames_strong: 3  # see strong_above
#     inherit_s: 0.5  # a new track appearing within gate_m of where a re-identification candidate's track ended, at most this long before, continues that candidate's count of frames (a tracker fragmenting a person's track does not restart the evidence), s
#     image_gate_s: 0.5  # image gate: for this long after the last sighting (robot yaw unchanged), a track whose box centre is near the last box counts as inside the motion gate (0 = ground gate only), s
#     image_gate_frac: 1.0  # image gate radius, as a fraction of max(box width, box height / 2) of the last sighting
#     gate_m: 0.8  # motion gate: base radius around the target's predicted position, m
#     gate_growth_mps: 0.6  # the motion gate grows by this much per second since the target was last seen, m/s
#     max_predict_s: 3.0  # the lost target's position is extrapolated (constant velocity) for at most this long, s
#     smoothing: 0.5  # exponential smoothing of the per-frame confidence: c = a c + (1-a) c_frame
#     motion_weight: 0.3  # fused confidence = appearance * ((1 - motion_weight) + motion_weight * m), m in [0, 1] the motion consistency with the target's predicted position
#     tentative_candidates: true  # tracks not yet confirmed by the tracker may be re-identification candidates (saves the tracker's confirmation frames when the target reappears; appearance still decides)
#     switch_margin: 0.25  # while tracking, another person whose appearance beats the target's track by this margin on accept_frames consecutive frames takes the target (undoes a wrong re-identification)
#     no_feature_confidence: 0.5  # appearance score used for a track without an appearance vector this frame

# controller:  # Following controller: distance, bearing, velocity and acceleration limits.
#   follow_distance_m: 2.0  # distance to keep to the person, m
#   follow_bearing_deg: 0.0  # bearing to keep the person at, deg (0 = straight ahead, > 0 = to the left)
#   min_distance_m: 1.0  # never drive closer than this, m: forward motion is limited so that the robot can brake before it
#   back_off: false  # closer than min_distance_m: back away (true) or only stop (false; safer for a base without rear sensing)
#   max_reverse_mps: 0.5  # backing-off speed limit, m/s
#   settle_reverse_mps: 0.0  # without back_off: the person standing and the robot closer than follow_distance_m (beyond the dead band), reverse at most this fast back to it, m/s (0 = never reverse; needs rear clearance)
#   max_range_m: 4.5  # person farther than this: stop (the estimate is unreliable that far); resume below max_range_m - range_hysteresis_m
#   range_hysteresis_m: 0.3  # hysteresis of the maximum-range stop, m
#   bearing_gate_deg: 45.0  # differential base: forward speed fades to zero as the bearing error reaches this, deg (turn in place first)
#   k_distance: 1.0  # distance gain, (m/s) per m of distance error
#   k_lateral: 1.0  # holonomic base: lateral gain, (m/s) per m of error
#   k_bearing: 2.5  # bearing gain, (rad/s) per rad of bearing error
#   velocity_feedforward: 0.8  # fraction of the person's velocity fed forward (0 = pure feedback)
#   distance_deadband_m: 0.1  # distance errors within this are ignored, m, full beyond twice it (continuous): no hunting around d_f
#   distance_settle_m: 0.02  # once the robot moves to close a distance error beyond distance_deadband_m, it closes it to within this before it holds still again (hysteresis), m: it settles at d_f, not at d_f + deadband
#   standing_speed_mps: 0.15  # person speeds below this count as standing, fed forward in full beyond twice it (continuous): estimate noise does not make the robot dither
#   max_linear_mps: 1.3  # linear speed limit |v|, m/s (Dingo 1.3)
#   max_linear_accel_mps2: 1.0  # linear acceleration limit, m/s^2 (Dingo 1.0)
#   person_decel_mps2: 1.0  # hardest deceleration assumed of the person when they stop, m/s^2: the robot keeps able to stop at follow_distance_m from where the person would come to rest (harder = larger gap while walking, a harder stop than assumed overshoots the follow distance)
#   approach_decel_mps2: 0.9  # deceleration the robot plans that stop with, m/s^2 (<= max_linear_accel_mps2; the margin below it absorbs tracking lag)
#   max_angular_rads: 4.0  # angular speed limit |w|, rad/s (Dingo 4.0)
#   max_angular_accel_rads2: 2.0  # angular acceleration limit, rad/s^2 (Dingo 2.0)
#   max_linear_jerk_mps3: 4.0  # linear jerk limit, m/s^3 (smoothness)
#   max_angular_jerk_rads3: 10.0  # angular jerk limit, rad/s^3
#   response_time_s: 0.25  # time constant with which the commanded velocity tracks the control law, s (larger = smoother, slower)
#   lost_decel_mps2: 0.8  # target lost or out of range: linear deceleration of the ramp to a stop, m/s^2 (<= max_linear_accel_mps2)
#   prediction_horizon_s: 0.5  # a target estimate is extrapolated with its velocity (and the robot's odometry) for at most this long
#   keep_clear: true  # keep clear of the other tracked people too: the approach speed toward each (where they are, and where they will be clear_lookahead_s later) is limited so that the robot can stop clear_distance_m from them; the camera sees only ahead, so this covers people in front, not beside or behind
#   clear_distance_m: 0.8  # distance kept to people other than the target, m, from base_link's origin to the person's centre: half the robot's length, a person's radius (~0.25 m) and a margin
#   clear_lookahead_s: 0.6  # the other people's positions are also extrapolated this far at their tracked velocity, s: the robot yields to someone about to cross its path
#   depth_stop: true  # depth stop: also stop before what the leg-height depth scan shows near the robot that no track owns (tracker.obstacles: a passer-by the camera's detector does not see, a chair): the speed along the direction of travel is limited so that the robot can stop depth_stop_distance_m before the nearest such point within depth_stop_corridor_m of its path (needs the scan: perception.legs with scan_while_moving)
#   depth_stop_distance_m: 0.6  # depth stop: distance kept from base_link's origin to the nearest obstacle point along the direction of travel, m: half the robot's length and a margin (the point is a surface, not a person's centre as for clear_distance_m)
#   depth_stop_corridor_m: 0.4  # depth stop: obstacle points within this of the line of travel (either side) are in the robot's path, m: half its width (Dingo ~0.26) and a margin; a gap narrower than twice this (a doorway) stops the robot (the line is straight: a turning robot sweeps a little more)
#   occluded_sigmas: 2.0  # target occluded (coasting on the tracker's prediction): the approach limit of the minimum distance is planned as if the person were this many standard deviations of the prediction's added uncertainty (radial std now vs. when last seen) nearer, so the robot slows as the uncertainty grows and never drives faster toward an uncertain position
#   search: true  # target lost: once stopped, turn toward the last bearing
#   search_delay_s: 1.0  # wait this long stopped before searching, s
#   search_timeout_s: 6.0  # search for at most this long, then stay stopped, s
#   search_angular_rads: 0.6  # turn rate while searching, rad/s

# safety:  # Safety: timeouts and stop conditions, hard limits on every command sent to the wheels.
#   perception_timeout_s: 0.25  # no fresh target estimate (found or not) for this long = stale perception: stop
#   command_timeout_s: 0.5  # no fresh controller command for this long: stop
#   depth_timeout_s: 1.0  # with the close-range path on (perception.legs), once depth images have arrived, or from the first frame when the source promises depth (source.realsense.depth, depth_path, the pixel world): none for this long = stale depth: stop (the depth stop and the legs are blind); null = off
#   max_linear_mps: 1.3  # hard limit on |(vx, vy)|, m/s; never exceeded
#   max_angular_rads: 4.0  # hard limit on |wz|, rad/s
#   max_linear_accel_mps2: 1.0  # hard limit on the change of linear velocity between ticks, m/s^2 (stops are exempt: zero is sent at once)
#   max_angular_accel_rads2: 2.0  # hard limit on the change of wz, rad/s^2
#   holonomic_lateral: true  # holonomic base: allow vy (false = vy always 0)

driver:  # Wheel driver: backend name, base model and geometry, motor start-up and streaming, CAN bus.
  name: mock  # backend: mock, dingo, twist (velocity commands to another process), or any name registered under the 'rpfd.drivers' entry point group
  model: dingo-d  # base: dingo-d (differential, 2 motors) or dingo-o (mecanum, 4 motors, strafes)
  # wheel_radius_m: null  # wheel radius, m; null = model default (D 0.049, O 0.050)
  # wheel_separation_m: null  # dingo-d: wheel separation, m; null = 0.4523 (newer configs say 0.3756: calibrate)
  # mecanum_k_m: null  # dingo-o: k = lx + ly, m; null = 0.4954 (newer 0.4704)
  # motors: null  # wheel motors in the model's wheel order; null = model default (D: left 2 +1, right 3 -1; O: FL 2 +1, FR 3 -1, RL 4 +1, RR 5 -1)
  # gear_ratio: 24.0  # motor revolutions per wheel revolution
  # encoder_lines: 10  # encoder counts per motor revolution (CFG_ENC_LINES)
  # gain_p: 0.025  # Puma speed loop proportional gain (16.16)
  # gain_i: 0.005  # Puma speed loop integral gain (16.16)
  # gain_d: 0.0  # Puma speed loop derivative gain (16.16)
  # max_wheel_speed_rads: 40.0  # wheel speed limit, rad/s; faster commands are scaled down on all wheels together (path curvature kept)
  # stream_hz: 50.0  # rate at which set points are streamed, Hz (25-50)
  # command_timeout_s: 0.25  # no fresh command for this long = ramp the wheels to zero (the driver's own watchdog)
  # timeout_decel_mps2: 1.0  # linear deceleration of that ramp, m/s^2
  # timeout_decel_radps2: 2.0  # angular deceleration of that ramp, rad/s^2
  # startup_timeout_s: 5.0  # connect(): every motor configured and verified within this time, or DriverError
  # status_poll_s: 0.1  # status frames older than this are polled with zero-length reads
  # status_timeout_s: 0.5  # no status frame from a motor for this long = driver error (wheels stopped)
  # can:  # CAN bus
  #   interface: socketcan  # python-can interface: socketcan (vcan0 on the robot), slcan (the serial path, /dev/ttycan0) or virtual (in-process, tests and the emulator)
  #   channel: vcan0  # netdev (socketcan), tty (slcan) or channel name (virtual)
  #   bitrate: 1000000  # CAN bit rate, bit/s (the Dingo bus runs at 1 Mbit/s)
  #   tty_baudrate: 115200  # slcan only: serial baud rate of the tty
  #   send_timeout_s: 0.1  # a frame not handed to the bus within this is a send failure (driver error, wheels stopped), s
  #   slcan_settle_s: 2.0  # slcan only: wait after opening the tty before configuring the adapter, s (python-can's default 2 s; a pty needs none)
  # mock:  # mock backend settings
  #   wheel_tau_s: 0.05  # first-order lag of each wheel's speed loop, s (0 = ideal)
  #   latency_s: 0.0  # delay before a command reaches the wheels, s
  #   speed_noise_std: 0.0  # std of the noise on measured wheel speeds, rad/s
  #   seed: 0  # seed of the noise generator (runs are reproducible)
  #   realtime: true  # advance the simulation on the wall clock; false = only by advance(dt)
  # twist:  # twist backend settings
  #   transport: udp  # udp: one datagram per command to host:port; serial: one line per command on device
  #   format: json  # json: geometry_msgs/Twist-shaped objects; text: 'twist SEQ VX VY WZ' lines (docs/motion.md)
  #   host: 127.0.0.1  # udp: address of the process that drives the base
  #   port: 9870  # udp: its port
  #   bind_address: 127.0.0.1  # udp: local address the commands are sent from and answers (odometry, status) received on
  #   bind_port: 0  # udp: local port for the answers; 0 = any free port
  #   device: /dev/ttyUSB0  # serial: tty (or pyserial URL) of the base
  #   baudrate: 115200  # serial: baud rate
  #   base: diff  # diff: vy is always sent as 0; holonomic: the base strafes
  #   odometry: commanded  # commanded: integrate the twists sent (dead reckoning, the real motion is not measured); remote: the base's 'odom' answers
  #   require_status: false  # drive only while the base answers (status or odometry) within peer_timeout_s; implied by odometry: remote
  #   peer_timeout_s: 0.5  # no answer from the base for this long = driver error (wheels stopped), when answers are expected, s
  # options: {}  # settings of a third-party backend (an 'rpfd.drivers' entry point), handed to it as they are: the backend checks them

source:  # Frame source: RealSense, video, webcam, image folder, MCAP log or the simulated world.
  kind: sim  # where frames come from: sim (perception bypassed), pixels (the simulated world rendered as real-pixel images, perception runs), realsense, video file, webcam (OpenCV), images (a folder, sorted by name) or mcap (a log written by rpfd)
  # path: null  # file/folder for video, images and mcap sources
  # device: 0  # webcam: OpenCV device index (/dev/videoN)
  # fps: 30.0  # images: frame rate to assume; video/webcam: used when the file or device does not say
  # realtime: true  # video/images/mcap: pace frames at their recorded rate (false = as fast as the pipeline takes them, no frame dropped)
  # loop: false  # video/images: start again at the end instead of stopping
  # depth_path: null  # video/images: a folder of recorded depth images aligned to the frames (16-bit PNG or .npy, named like each image, or by frame index 000012.png for a video: the real-pixel harness's depth/)
  # depth_scale: 0.001  # video/images depth_path: metres per depth unit
  # mcap_from: frames  # mcap source: re-run perception on the logged images, or use the logged detections
  # realsense:  # RealSense settings
  #   serial: null  # device serial number; null = the first camera found
  #   width: 1280  # colour stream width, px
  #   height: 720  # colour stream height, px
  #   fps: 30  # colour stream rate, frames/s
  #   depth: false  # also stream depth (each colour frame gets the depth frame of its instant, see depth_tolerance_s; logged; the close-range path perception.legs uses it)
  #   depth_tolerance_s: null  # a colour frame gets the depth frame nearest to it in device time (same timestamp domain) if at most this far apart, else none (a frame without depth: the tracker holds the last scan's obstacles, safety.depth_timeout_s stops the wheels if it lasts); null = half a frame period, 1/(2 fps)
  #   depth_wait_s: null  # how long a colour frame may wait for the depth frame of its instant when that has not arrived yet (depth lagging colour, a dropped depth frame): the frame is handed on, and stamped with the pipeline clock and odometry, up to that much later; 0 = never wait; null = one frame period, 1/fps
  #   imu: false  # also stream the IMU (accel + gyro; logged)
  #   use_device_intrinsics: true  # replace camera.fx/fy/cx/cy/width/height by the intrinsics read from the device
  #   frame_timeout_s: 1.0  # no frame for this long = camera stalled; reconnect
  #   reconnect_min_s: 0.5  # first reconnection delay after an unplug, s
  #   reconnect_max_s: 8.0  # reconnection back-off cap, s (doubles each failure)

logging:  # MCAP logging of everything (frames, calibration, detections, tracks, target, commands, odometry, status).
  enabled: true  # write an MCAP log of the run
  directory: logs  # directory of the logs (created); relative to the working directory
  prefix: sim  # file name prefix: PREFIX-YYYYmmdd-HHMMSS-NNN.mcap
  # images: true  # log camera frames as JPEG (foxglove.CompressedImage)
  # image_every: 1  # log one frame in N (the detections of every frame are logged)
  # depth_every: 1  # log one depth image in N (raw 16-bit: ~0.8-1.8 MB each, 25-55 MB/s at 30 fps); 0 = none (the close-range path's leg-height scans are logged with every frame's detections)
  # jpeg_quality: 80  # JPEG quality of logged frames
  # compression: zstd  # MCAP chunk compression
  # chunk_kib: 1024  # chunk size, KiB: a crash loses at most the last chunk
  # flush_s: 1.0  # close the current chunk at least this often, s (bounds loss on a crash)
  # rotate_mb: 1024.0  # start a new file beyond this size, MB
  # rotate_minutes: 30.0  # start a new file after this long, minutes
  # min_free_mb: 500.0  # disk-space guard: below this free space, stop logging images; below a quarter of it, stop logging entirely (driving continues)
  # keep_files: 0  # delete the oldest logs beyond this many files (0 = keep all)
  # live:  # live view in Foxglove (WebSocket)
  #   enabled: false  # serve the live view (also: rpfd run --live)
  #   address: 127.0.0.1  # address to listen on: loopback (this computer; an SSH tunnel from elsewhere) or 0.0.0.0 / an interface's address (the network; under systemd install systemd/rpfd-network.conf)
  #   port: 8765  # TCP port (Foxglove's default 8765; 0 = any free port)
  #   image_every: null  # send one camera frame in N to the viewer; null = logging.image_every (the same JPEG serves both)
  #   backlog: 64  # messages queued per viewer; a slower viewer loses its oldest ones
  #   commands: true  # offer the operator commands (select, reset, estop, release, status) as Foxglove services: whoever reaches the port can stop or redirect the robot

daemon:  # Daemon loop rates, queues, executor, health and failure policy.
  control_hz: 30.0  # control loop rate on the latest estimate, Hz
  # queue_size: 1  # bounded queues between stages; the oldest frame is dropped when full (latency beats throughput)
  # tick_on_estimate: true  # also run a control tick as soon as a new estimate is ready (frame-to-command latency = processing time, not up to one control period more)
  # inference_threads: 1  # executor threads for model inference
  # diagnostics_hz: 1.0  # health/diagnostics publication rate, Hz
  # on_driver_error: exit  # a driver failure: exit non-zero (systemd restarts us) or stop and reconnect
  # driver_retries: 5  # recover mode: reconnection attempts before giving up
  # driver_retry_s: 1.0  # recover mode: delay between reconnection attempts, s
  # on_source_end: stop  # when a finite source (file, log) ends: stop the daemon or keep the wheels stopped and wait
  # duration_s: null  # stop after this long (clock seconds); null = run until stopped (the sim uses sim.duration_s)
  # watchdog: true  # send systemd WATCHDOG=1 keep-alives when $WATCHDOG_USEC is set (only while the control loop is alive)
  # stop_timeout_s: 2.0  # clean shutdown budget before the log is closed anyway, s
  # command_socket: null  # Unix socket for operator commands (rpfd ctl: select, reset, estop, release, status); null = $RUNTIME_DIRECTORY/rpfd.sock when systemd sets RUNTIME_DIRECTORY, else no command socket

sim:  # Simulated world (people, robot, duration): a closed loop through the mock driver.
  duration_s: 60.0  # length of the simulated run, s (at most ~1 h: the scenario generator's limit, with the world's margin)
  realtime: false  # run at wall-clock speed (true) or as fast as the CPU allows on a simulated clock the whole pipeline uses (false)
  seed: 0  # random seed: the same seed and profile give the same run
  # scenario: null  # name of a harness preset (rpfd.sim.scenario.PRESETS) whose people and detector noise replace sim.people / sim.noise; null = those keys
  people:  # the people; people[0] is the target. Waypoints in odom (= the world), m; the robot starts at the origin facing +x
    - role: target          # the person to follow (named to the tracker on the first frame it is seen)
      waypoints: [[2.0, 0.0], [6.0, 0.0], [8.0, 3.0], [6.0, 6.0], [2.0, 6.5], [0.0, 3.0], [2.0, 0.5], [6.0, 0.0]]
      dwell: [2.0, 1.0, 0.0, 1.5, 0.0, 0.0, 1.0, 2.0]   # seconds standing at each waypoint
      speed: 0.8            # cruise speed, m/s
      stature: 1.70         # m
      width: 0.52           # body width with the arms, m
      jitter: 0.0           # per-seed waypoint jitter std, m
    - role: other           # a passer-by crossing the target's path ahead of the robot
      waypoints: [[7.5, -3.0], [7.5, 4.0], [8.5, 6.5], [4.0, 8.0], [3.5, 2.0], [6.0, -2.0]]
      start_time: 4.0       # stands at the first waypoint until then, s
      speed: 1.0
      stature: 1.82
      width: 0.55
      jitter: 0.0
    - role: other           # someone walking across the room later
      waypoints: [[9.5, 8.0], [3.0, 4.0], [-1.5, 1.0]]
      start_time: 20.0
      speed: 0.9
      stature: 1.62
      width: 0.48
      jitter: 0.0
    # more PersonSpec keys: present [t_enter, t_exit], turn_rate, lookalike_cosine (role lookalike),
    # initial_heading_deg, final_heading_deg (rpfd/sim/scenario.py)
  # noise: null  # simulated detector noise (rpfd.sim.render.RenderNoise keys); null = its defaults
  camera_fps: 30.0  # simulated camera rate, frames/s
  # physics_hz: 100.0  # world integration rate, Hz
  # camera_latency_s: 0.0  # delay from exposure to delivery of a frame, s
  # feature_dim: 32  # length of the simulated appearance vectors
  # truth_hz: 10.0  # rate of the ground truth written to the log, Hz
  # settle_s: 3.0  # summary: ignore the distance error during the first seconds (the robot is still closing in)
  # match_radius_m: 0.75  # summary: an estimate within this distance of a person is attributed to them (identity switches, lost time)
  # pixels:  # source.kind pixels: the real-pixel scene rendered from the robot's pose (real detector in the loop)
  #   scene: follow-away  # real-pixel scene (rpfd pixels list); its people and room are used, its robot script is not (the controller drives); sim.duration_s, seed and camera_fps apply, the camera is the profile's
  #   scene_file: null  # a scene of your own (YAML, rpfd.sim.pixels.scenes.PixelScene keys) instead of the preset
  #   depth: true  # render the aligned depth image with every frame (logged as /camera/depth like a RealSense stream)
  #   name_target: true  # name the target on the first frame a detection overlaps its true box (IoU >= 0.3); false: the identifier's automatic choice
