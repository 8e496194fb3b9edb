% top88: SIMP compliance minimisation on a regular grid of unit Q4 elements, after the
% algorithm of Andreassen, Clausen, Schevenels, Lazarov and Sigmund (2011), "Efficient topology
% optimization in MATLAB using 88 lines of code" (Struct. Multidisc. Optim. 43:1-16): modified
% SIMP (Emin + x^p (E0 - Emin)), a sensitivity (ft = 1) or density (ft = 2) filter of radius
% rmin, optimality-criteria updates with move 0.2, stop when no density changes by more than
% 0.01. Written for the explore benchmark (benches/explore_bench.rs); the element matrix is
% integrated here by 2x2 Gauss quadrature rather than typed in.
%
% problem: 'mbb' (the paper's half MBB beam) or 'cantilever' (left edge clamped, unit load at
% mid-height of the right edge, as in the explore benchmark).
% Prints one line: "top88 <problem> <nelx>x<nely>: <iterations> iterations, compliance <c>,
% <seconds> s".
function [c, loop] = top88(nelx, nely, volfrac, penal, rmin, ft, problem, maxloop)
  if nargin < 7, problem = 'cantilever'; end
  if nargin < 8, maxloop = 1000; end
  t0 = tic;
  E0 = 1; Emin = 1e-9; nu = 0.3;
  KE = q4_stiffness(nu);
  % Nodes are numbered column by column, top to bottom; element dofs counter-clockwise from
  % the lower-left node, x then y.
  nodenrs = reshape(1:(1 + nelx) * (1 + nely), 1 + nely, 1 + nelx);
  edofVec = reshape(2 * nodenrs(1:end-1, 1:end-1) + 1, nelx * nely, 1);
  edofMat = repmat(edofVec, 1, 8) + repmat([0 1 2*nely+[2 3 0 1] -2 -1], nelx * nely, 1);
  iK = reshape(kron(edofMat, ones(8, 1))', 64 * nelx * nely, 1);
  jK = reshape(kron(edofMat, ones(1, 8))', 64 * nelx * nely, 1);
  ndof = 2 * (nely + 1) * (nelx + 1);
  F = sparse(ndof, 1);
  U = zeros(ndof, 1);
  switch problem
    case 'mbb'
      F(2, 1) = -1;
      fixeddofs = union(1:2:2*(nely+1), ndof);
    otherwise
      % The mid-height node of the right edge (nely even: a node; odd: the one below).
      tipnode = (nely + 1) * nelx + floor(nely / 2) + 1;
      F(2 * tipnode, 1) = -1;
      fixeddofs = 1:2*(nely+1);
  end
  freedofs = setdiff(1:ndof, fixeddofs);
  % Filter weights: H(e, f) = max(0, rmin - dist(e, f)) over elements f near e.
  r = ceil(rmin) - 1;
  nfilter = nelx * nely * (2 * r + 1)^2;
  iH = ones(nfilter, 1); jH = ones(nfilter, 1); sH = zeros(nfilter, 1);
  k = 0;
  for i1 = 1:nelx
    for j1 = 1:nely
      e1 = (i1 - 1) * nely + j1;
      for i2 = max(i1 - r, 1):min(i1 + r, nelx)
        for j2 = max(j1 - r, 1):min(j1 + r, nely)
          k = k + 1;
          iH(k) = e1;
          jH(k) = (i2 - 1) * nely + j2;
          sH(k) = max(0, rmin - sqrt((i1 - i2)^2 + (j1 - j2)^2));
        end
      end
    end
  end
  H = sparse(iH(1:k), jH(1:k), sH(1:k));
  Hs = sum(H, 2);
  x = repmat(volfrac, nely, nelx);
  xPhys = x;
  loop = 0;
  change = 1;
  while change > 0.01 && loop < maxloop
    loop = loop + 1;
    sK = reshape(KE(:) * (Emin + xPhys(:)' .^ penal * (E0 - Emin)), 64 * nelx * nely, 1);
    K = sparse(iK, jK, sK);
    K = (K + K') / 2;
    U(freedofs) = K(freedofs, freedofs) \ F(freedofs);
    ce = reshape(sum((U(edofMat) * KE) .* U(edofMat), 2), nely, nelx);
    c = sum(sum((Emin + xPhys .^ penal * (E0 - Emin)) .* ce));
    dc = -penal * (E0 - Emin) * xPhys .^ (penal - 1) .* ce;
    dv = ones(nely, nelx);
    if ft == 1
      dc(:) = H * (x(:) .* dc(:)) ./ Hs ./ max(1e-3, x(:));
    else
      dc(:) = H * (dc(:) ./ Hs);
      dv(:) = H * (dv(:) ./ Hs);
    end
    % Optimality criteria: bisection on the volume multiplier.
    l1 = 0; l2 = 1e9; move = 0.2;
    while (l2 - l1) / (l1 + l2) > 1e-3
      lmid = 0.5 * (l2 + l1);
      xnew = max(0, max(x - move, min(1, min(x + move, x .* sqrt(-dc ./ dv / lmid)))));
      if ft == 1
        xPhys = xnew;
      else
        xPhys(:) = (H * xnew(:)) ./ Hs;
      end
      if sum(xPhys(:)) > volfrac * nelx * nely
        l1 = lmid;
      else
        l2 = lmid;
      end
    end
    change = max(abs(xnew(:) - x(:)));
    x = xnew;
  end
  printf('top88 %s %dx%d: %d iterations, compliance %.4f, %.3f s\n', problem, nelx, nely, loop, c, toc(t0));
end

% The plane-stress Q4 stiffness of a unit square element (E = 1, thickness 1), dofs ordered
% counter-clockwise from the lower-left node, by 2x2 Gauss quadrature of B' D B.
function KE = q4_stiffness(nu)
  D = [1 nu 0; nu 1 0; 0 0 (1 - nu) / 2] / (1 - nu^2);
  xi = [-1 1 1 -1]; eta = [-1 -1 1 1];
  g = 1 / sqrt(3);
  KE = zeros(8);
  for gp = [-g -g; g -g; g g; -g g]'
    % Shape function derivatives on [-1,1]^2; the element is [0,1]^2, so d/dx = 2 d/dxi.
    dN = [xi .* (1 + eta * gp(2)); eta .* (1 + xi * gp(1))] / 4 * 2;
    B = zeros(3, 8);
    B(1, 1:2:end) = dN(1, :);
    B(2, 2:2:end) = dN(2, :);
    B(3, 1:2:end) = dN(2, :);
    B(3, 2:2:end) = dN(1, :);
    % Weight 1 per point, Jacobian determinant 1/4.
    KE = KE + B' * D * B / 4;
  end
end
